"""Domain decomposition over a device mesh (``jax.shard_map``): emulated CPU devices, several
GPUs, or several processes (``jax.distributed``).  See docs/sharding.md."""

from .devices import initialize, resolve, use_cpu_devices
from .domain import ShardDomain, ShardPlan
from .parts import part_path, read_parts
from .stepping import advance, first_frame, force, initial_state, rollout

__all__ = ["ShardDomain", "ShardPlan", "advance", "first_frame", "force", "initial_state",
           "initialize", "resolve", "rollout", "use_cpu_devices"]
