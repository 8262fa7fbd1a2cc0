"""PPOConfig: the typed schema of PPO fine-tuning (optimiser, GAE, clipped loss, prior, collection, curriculum).

Defaults are sized for the 2-core CPU machine and a pretrained FocalAD: small steps and a prior pull, because
the policy starts good and PPO's job is to make it robust, not to learn driving from scratch. Each field's
``doc`` says why its default is what it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from focalad_rl.config import ConfigError, param

#: the adversarial share never exceeds this, so at least 10 % of episodes stay nominal (no forgetting)
MAX_ADVERSARIAL_SHARE = 0.9
#: how rollouts are collected (algos/collectors.py builds each)
COLLECTOR_BACKENDS = ("single", "multisync", "ray")


@dataclass
class CurriculumConfig:
    """Share of adversarial episodes over training: linear from ``start`` to ``end`` over the first
    ``ramp_fraction`` of total_frames, then held at ``end``; capped at 0.9 so >= 10 % stay nominal."""

    start: float = param(0.1, low=0.0, high=MAX_ADVERSARIAL_SHARE,
                         doc="begin mostly nominal: the pretrained policy has only seen nominal driving")
    end: float = param(0.9, low=0.0, high=MAX_ADVERSARIAL_SHARE,
                       doc="end mostly adversarial (robustness is the goal), 10 % nominal against forgetting")
    ramp_fraction: float = param(0.5, low=0.0, high=1.0,
                                 doc="ramp over the first half, then train the second half at the target mix")

    def adversarial_share(self, progress: float) -> float:
        """Adversarial probability at ``progress`` = frames done / total_frames (clamped to [0, 1])."""
        progress = min(max(progress, 0.0), 1.0)
        if self.ramp_fraction == 0.0:
            return self.end
        t = min(progress / self.ramp_fraction, 1.0)
        return self.start + t * (self.end - self.start)


@dataclass
class PPOConfig:
    """Hyper-parameters of ``focalad-rl finetune`` (clipped PPO with an imitation prior)."""

    lr: float = param(3e-5, low=0.0, high=1.0,
                      doc="Adam step; 10x below pretraining so the first updates do not wreck the prior")
    critic_lr: float = param(1e-3, low=0.0, high=1.0,
                             doc="the fresh value head learns 10x faster than the pretrained actor moves")
    lr_schedule: str = param("linear", choices=("constant", "linear"),
                             doc="linear decay to 0 (the sota PPO recipe) damps late, noisy updates")
    gamma: float = param(0.99, low=0.0, high=1.0,
                         doc="discount per 0.5 s decision: ~50 s horizon, longer than any episode")
    gae_lambda: float = param(0.95, low=0.0, high=1.0, doc="standard GAE bias/variance trade-off")
    clip_epsilon: float = param(0.2, low=0.0, high=1.0, doc="PPO's usual trust region on the ratio")
    entropy_coeff: float = param(0.0, low=0.0, high=1.0,
                                 doc="off: σ is learned and the prior KL already keeps the mode weights spread")
    critic_coeff: float = param(0.5, low=0.0, high=100.0, doc="value loss weight (shared backbone), CleanRL's")
    kl_coeff: float = param(0.05, low=0.0, high=100.0,
                            doc="pull toward the pretrained policy; small, so adversarial reward can still move it")
    imitation_coeff: float = param(0.1, low=0.0, high=100.0,
                                   doc="auxiliary imitation loss on expert batches keeps motion/ELAI heads trained")
    epochs: int = param(4, low=1, high=100, doc="passes over each batch; few, since rollouts are expensive on CPU")
    minibatch_size: int = param(64, low=1, high=1_000_000, doc="frames per gradient step")
    frames_per_batch: int = param(512, low=1, high=10_000_000,
                                  doc="frames collected between updates: ~40 short episodes on 2 cores")
    total_frames: int = param(100_000, low=1, high=1_000_000_000, doc="total env decisions (0.5 s each)")
    max_grad_norm: float = param(0.5, low=0.0, high=1e6, doc="gradient clipping, the sota PPO value")
    critic_warmup_iters: int = param(5, low=0, high=1_000_000,
                                     doc="first batches train only the value head: a fresh critic's GAE is noise")
    critic_trains_backbone: bool = param(False,
                                         doc="off: value gradients stop at the ELAI features, so the critic "
                                             "cannot drag the pretrained actor around")
    init_log_std: float = param(math.log(0.3), low=-5.0, high=2.0,
                                doc="log m; 0.3 m waypoint noise, a tenth of a lane, explores without leaving it")
    num_envs: int = param(2, low=1, high=4096,
                          doc="envs stepped in parallel (split across workers), about one per CPU core")
    collector: str = param("single", choices=COLLECTOR_BACKENDS,
                           doc="single-process by default: worker start-up (spawn) dominates on 2 cores; "
                               "multisync = worker processes, ray = Ray actors (docs/scaling.md)")
    num_workers: int = param(2, low=1, high=1024,
                             doc="multisync/ray: worker processes, each runs num_envs / num_workers envs and "
                                 "its own policy copy; single ignores it")
    ray_address: str | None = param(None, doc="ray: None starts a local Ray; 'auto' or 'host:6379' joins the "
                                              "cluster `ray start --head` started")
    ray_num_cpus: float = param(1.0, low=0.0, high=1024.0,
                                doc="ray: CPUs reserved per worker; one env stepping plus inference fills a core")
    ray_num_gpus: float = param(0.0, low=0.0, high=64.0,
                                doc="ray: GPUs reserved per worker (fractions share one); 0 keeps workers on CPU")
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    seed: int = param(0, low=0, doc="seeds torch, the envs and the collector")

    def __post_init__(self) -> None:
        if self.minibatch_size > self.frames_per_batch:  # a minibatch larger than the batch never fills
            raise ConfigError(f"ppo: minibatch_size={self.minibatch_size} exceeds "
                              f"frames_per_batch={self.frames_per_batch}")
        if self.frames_per_batch > self.total_frames:
            raise ConfigError(f"ppo: frames_per_batch={self.frames_per_batch} exceeds "
                              f"total_frames={self.total_frames}")
        if self.collector != "single":  # each worker runs an equal share of envs and of every batch
            if self.num_envs % self.num_workers:
                raise ConfigError(f"ppo: num_envs={self.num_envs} is not a multiple of "
                                  f"num_workers={self.num_workers} (ppo.collector={self.collector})")
            if self.frames_per_batch % self.num_workers:
                raise ConfigError(f"ppo: frames_per_batch={self.frames_per_batch} is not a multiple of "
                                  f"num_workers={self.num_workers} (ppo.collector={self.collector})")

    def learning_rate(self, progress: float, base: float | None = None) -> float:
        """The learning rate at ``progress`` = frames done / total_frames (of ``base``, default ``lr``)."""
        base = self.lr if base is None else base
        if self.lr_schedule == "constant":
            return base
        return base * max(0.0, 1.0 - progress)
