"""focalad_rl.data: expert episodes → memory-mapped TensorDict shards (+ manifest) → training samples.

Reading a dataset needs only torch and tensordict; collecting (``focalad-rl collect``, :func:`collect`) also
needs highway-env and is imported on demand::

    from focalad_rl.data import load_split, minibatches
    train = load_split("data/expert", "nominal-train")
"""

from focalad_rl.data.config import SPLITS, CollectConfig, SplitConfig
from focalad_rl.data.dataset import ShardedSplit, load_manifest, load_split, minibatches, open_split
from focalad_rl.data.shards import FORMAT_VERSION, DatasetError

__all__ = ["FORMAT_VERSION", "SPLITS", "CollectConfig", "DatasetError", "ShardedSplit", "SplitConfig",
           "load_manifest", "load_split", "minibatches", "open_split"]
