"""The n-shot transfer methods of Bäuml and Tulbure's material paper, behind one interface.

Public names are re-exported here, each imported from its module when first asked for, so the
registry's names (``tactile-tune list``) cost no torch import; see :mod:`tactile_tune.methods.base`
for the interface and :mod:`tactile_tune.methods.registry` for lookup by name.
"""

import importlib

_WHERE = {
    "FewShotMethod": "base",
    "KnowledgeContext": "base",
    "concept_penalty": "concept_learning",
    "ol_prior": "concept_learning",
    "contrastive_loss": "knowledge",
    "train_knowledge": "knowledge",
    "train_siamese": "knowledge",
    "NearestNeighbour": "nearest_neighbour",
    "Siamese": "nearest_neighbour",
    "OutputLayer": "output_layer",
    "OutputLayerFCL": "output_layer",
    "OutputLayerMean": "output_layer",
    "OutputLayerOpt": "output_layer",
    "ProtoNet": "prototypes",
    "SimpleShot": "prototypes",
    "create_method": "registry",
    "method_class": "registry",
    "method_names": "registry",
    "parse_methods": "registry",
    "register_method": "registry",
    "NoKnowledge": "scratch",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):  # PEP 562: a module attribute looked up on first use
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
