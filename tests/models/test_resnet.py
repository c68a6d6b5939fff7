import pytest
import torch

from tactile_tune.errors import InputError
from tactile_tune.models.registry import create_model, model_names

# The ResNets of models/resnet.py: what these tests check the internals of.  Any glove network
# meets the contract of tests/models/test_registry.py; a new one need not be a ResNet.
GLOVE = ["resnet10_v1", "resnet18", "resnet18_3x3", "resnet50", "resnet50_3x3"]


def test_registry_has_the_papers_models():
    assert set(GLOVE) <= set(model_names("glove"))
    with pytest.raises(InputError, match="unknown model 'resnet11'"):
        create_model("resnet11")


@pytest.mark.parametrize("name", GLOVE)
@pytest.mark.parametrize("n_frames", [1, 3])
def test_shapes(name, n_frames):
    model = create_model(name, n_classes=27, n_frames=n_frames).eval()
    x = torch.randn(2, n_frames, 32, 32)
    assert model(x).shape == (2, 27)
    assert model.forward_features(x).shape == (2, model.feature_dim)
    assert (model.fuse is None) == (n_frames == 1)


def test_resnet10_v1_is_the_papers_layer_list():
    model = create_model("resnet10_v1", n_classes=27, n_frames=1)
    assert sum(p.numel() for p in model.fc.parameters()) == 3483  # FC 128 -> 27
    convs = [m for m in model.modules() if isinstance(m, torch.nn.Conv2d) and m.kernel_size == (3, 3)]
    assert len(convs) == 9  # stem + 4 + 4; with the FC, 10 weight layers
    assert model.feature_dim == 128
    assert isinstance(model.trunk[2], torch.nn.Dropout) and model.trunk[2].p == 0.4


def test_frames_share_one_trunk():
    """Permuting the frames of a sample permutes the fusion input, not the trunk output."""
    torch.manual_seed(0)
    model = create_model("resnet10_v1", n_frames=2).eval()
    x = torch.randn(1, 2, 32, 32)
    a = model.trunk(x[:, 0:1])
    b = model.trunk(x[:, 1:2])
    both = model.trunk(x.reshape(2, 1, 32, 32))
    torch.testing.assert_close(both, torch.cat([a, b]))


@pytest.mark.parametrize("name", GLOVE)
def test_mean_fusion_has_no_parameters_and_averages_the_frames_maps(name):
    torch.manual_seed(0)
    conv = create_model(name, n_frames=7)
    mean = create_model(name, n_frames=7, fusion="mean")
    one = create_model(name, n_frames=1)
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    head = count(conv.fuse)  # N*C*C + 2C: grows with N
    assert head == 7 * conv.feature_dim**2 + 2 * conv.feature_dim
    assert mean.fuse is None and count(mean) == count(one) == count(conv) - head
    # the same weights: a sample's features are the mean of its frames' pooled maps
    mean.load_state_dict(one.state_dict())
    mean.eval(), one.eval()
    x = torch.randn(2, 7, 32, 32)
    maps = torch.stack([one.trunk(x[:, i : i + 1]) for i in range(7)], 1).mean(1)
    torch.testing.assert_close(mean.forward_features(x), one.pool(maps).flatten(1))
    with pytest.raises(ValueError, match="unknown fusion 'max'"):
        create_model(name, n_frames=2, fusion="max")
    with pytest.raises(ValueError, match="built for 1 frame"):  # not silently averaged
        one(x)


# Worked out by hand, per network on a (1, 32, 32) frame with 27 classes (BN: 2 per channel).
# BasicBlock(cin, w): 9*cin*w + 9*w*w + 4w, plus cin*w + 2w when it projects the shortcut.
# Bottleneck(cin, w): cin*w + 9*w*w + w*4w + 2w + 2w + 8w, plus cin*4w + 8w when it projects.
_B18 = (
    2 * (9 * 64 * 64 * 2 + 4 * 64)  # stage 1: 147,968
    + (9 * 64 * 128 + 9 * 128 * 128 + 4 * 128 + 64 * 128 + 2 * 128)
    + (2 * 9 * 128 * 128 + 4 * 128)
    + (9 * 128 * 256 + 9 * 256 * 256 + 4 * 256 + 128 * 256 + 2 * 256)
    + (2 * 9 * 256 * 256 + 4 * 256)
    + (9 * 256 * 512 + 9 * 512 * 512 + 4 * 512 + 256 * 512 + 2 * 512)
    + (2 * 9 * 512 * 512 + 4 * 512)
)


def _bottleneck(cin: int, w: int, project: bool) -> int:
    return cin * w + 9 * w * w + w * 4 * w + 12 * w + ((cin * 4 * w + 8 * w) if project else 0)


_B50 = sum(
    _bottleneck(cin, w, j == 0)
    for cin0, w, n in ((64, 64, 3), (256, 128, 4), (512, 256, 6), (1024, 512, 3))
    for j, cin in enumerate([cin0] + [4 * w] * (n - 1))
)
STEM7, STEM3 = 49 * 64 + 128, 9 * 64 + 128
# name: (first conv kernel, stride), each stage's output (C, H, W) after the stem, parameters at N = 1
ARCHS = {
    "resnet10_v1": (
        (3, 1),
        [(64, 16, 16), (64, 16, 16), (128, 8, 8)],
        STEM3
        + 2 * (9 * 64 * 64 * 2 + 4 * 64)
        + (9 * 64 * 128 + 9 * 128 * 128 + 4 * 128 + 64 * 128 + 2 * 128)
        + (2 * 9 * 128 * 128 + 4 * 128)
        + 128 * 27
        + 27,
    ),
    "resnet18": ((7, 2), [(64, 8, 8), (64, 8, 8), (128, 4, 4), (256, 2, 2), (512, 1, 1)], STEM7 + _B18 + 512 * 27 + 27),
    "resnet50": (
        (7, 2),
        [(64, 8, 8), (256, 8, 8), (512, 4, 4), (1024, 2, 2), (2048, 1, 1)],
        STEM7 + _B50 + 2048 * 27 + 27,
    ),
    "resnet18_3x3": (
        (3, 1),
        [(64, 16, 16), (64, 16, 16), (128, 8, 8), (256, 4, 4), (512, 2, 2)],
        STEM3 + _B18 + 512 * 27 + 27,
    ),
    "resnet50_3x3": (
        (3, 1),
        [(64, 16, 16), (256, 16, 16), (512, 8, 8), (1024, 4, 4), (2048, 2, 2)],
        STEM3 + _B50 + 2048 * 27 + 27,
    ),
}


def test_every_resnet_has_a_worked_out_structure():
    assert set(ARCHS) == set(GLOVE)


def test_the_hand_counts_match_torchvision_s_published_totals():
    """torchvision's resnet18 / resnet50 (3 channels, 1000 classes) have 11,689,512 / 25,557,032."""
    assert 3 * 49 * 64 + 128 + _B18 + 512 * 1000 + 1000 == 11_689_512
    assert 3 * 49 * 64 + 128 + _B50 + 2048 * 1000 + 1000 == 25_557_032


@pytest.mark.parametrize("name", GLOVE)
def test_stem_stages_and_parameter_count(name):
    (kernel, stride), shapes, params = ARCHS[name]
    model = create_model(name, n_classes=27, n_frames=1).eval()
    first = model.stem[0]
    assert (first.kernel_size, first.stride, first.in_channels) == ((kernel, kernel), (stride, stride), 1)
    assert isinstance(model.stem[3], torch.nn.MaxPool2d) and model.stem[3].stride == 2
    out, seen = torch.zeros(1, 1, 32, 32), []
    with torch.no_grad():
        for part in model.trunk:
            out = part(out)
            if not isinstance(part, torch.nn.Dropout):
                seen.append(tuple(out.shape[1:]))
    assert seen == shapes
    assert sum(p.numel() for p in model.parameters()) == params
    fused = create_model(name, n_classes=27, n_frames=3)
    c = shapes[-1][0]  # N = 3 adds the 1x1 fusion conv (3c -> c) and its BN
    assert sum(p.numel() for p in fused.parameters()) == params + 3 * c * c + 2 * c
