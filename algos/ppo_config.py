"""PPOConfig: the typed schema of PPO fine-tuning (optimiser, GAE, clipped loss, prior, collection, curriculum).

Defaults are sized for the 2-core CPU machine. ``head`` (a :class:`~focalad_rl.model.head_spec.HeadSpec`) says
what the policy head is and which parts of FocalAD learn: with the backbone frozen (``train: [head]``) PPO trains
the head and a critic on cached backbone outputs; with backbone parts named, each gets its own Adam group and
rate, and the backbone runs inside every minibatch. Each field's ``doc`` says why its default is what it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from focalad_rl.config import ConfigError, param
from focalad_rl.model.head_spec import HeadSpec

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
    """Hyper-parameters of ``focalad-rl finetune`` (clipped PPO on the executed refinement, prior KL)."""

    head: HeadSpec = field(default_factory=HeadSpec)
    hold_decisions: int = param(1, low=1, high=100,
                                doc="decisions each refinement noise draw is held for while collecting (1: a new "
                                    "draw every 0.5 s; 4: a push to brake lasts 2 s)")
    hold_mode_decisions: int = param(1, low=1, high=100,
                                     doc="decisions each mode/lane draw (Gumbel noise) is held for while collecting "
                                         "(2: a sampled change lasts 1 s, which takes the pretrained planner one lane over)")
    anchor_coeff: float = param(0.0, low=0.0, high=1000.0,
                                doc="weight of KL(π ‖ π_pretrained) on expert-driven nominal dataset states "
                                    "(algos/anchor.py): keeps the refinement off in ordinary traffic; 0: off")
    anchor_mean_std: float = param(0.0, low=0.0, high=100.0,
                                   doc="σ (m/s², m) at which the anchor scores the mean refinement's shift, instead "
                                       "of the exploration σ (≈1 m/s², where a 0.05 m/s² brake is nearly free yet "
                                       "adds 6.5% open-loop L2); 0: the exploration σ")
    anchor_max_criticality: float = param(1.0, low=0.0, high=1.0,
                                          doc="the anchor draws only dataset scenes where no present agent's "
                                              "criticality label exceeds this (1: every scene): it holds the plan "
                                              "where nothing is critical and leaves RL free where a car is about "
                                              "to come close, as an adversary does")
    anchor_from_frames: int = param(0, low=0, high=1_000_000_000,
                                    doc="frames collected before the anchor acts (0: from the first update): PPO "
                                        "first finds what the reward asks for, then the anchor holds calm traffic")
    anchor_samples: int = param(4096, low=1, high=10_000_000,
                                doc="dataset scenes the anchor draws its minibatches from (cached once)")
    value_hidden_dim: int = param(128, low=8, high=4096, doc="width of the value MLP")
    lr: float = param(3e-4, low=0.0, high=1.0, doc="Adam step of the refinement head (fresh, small)")
    log_std_lr: float = param(3e-4, low=0.0, high=1.0, doc="Adam step of the refinement's log σ, its own group")
    critic_lr: float = param(1e-3, low=0.0, high=1.0, doc="Adam step of the value MLP, its own group")
    lr_schedule: str = param("linear", choices=("constant", "linear"),
                             doc="linear decay to 0 of every group from its own base rate")
    encoder_lr: float = param(1e-5, low=0.0, high=1.0,
                              doc="Adam step of FocalAD's scene encoder when head.train names it (pretrained: "
                                  "30-100x below the fresh head's)")
    elai_lr: float = param(3e-5, low=0.0, high=1.0, doc="Adam step of ELAI when head.train names it")
    planner_lr: float = param(3e-5, low=0.0, high=1.0,
                              doc="Adam step of the motion planner (decoder) when head.train names it")
    max_grad_norm_backbone: float = param(1.0, low=0.0, high=1e6,
                                          doc="gradient clipping of the learning backbone parts, together and "
                                              "apart from the head's (0: measure only)")
    bc_coeff: float = param(0.0, low=0.0, high=1000.0,
                            doc="weight of the imitation term on nominal dataset samples (plan + motion + FLA + "
                                "score losses of pretraining, the finetune section's `imitation` weights) added "
                                "to every actor step; acts only on backbone parts that learn; 0: off")
    bc_batch_size: int = param(64, low=1, high=100_000, doc="dataset samples per imitation minibatch")
    bc_samples: int = param(4096, low=1, high=10_000_000,
                            doc="dataset samples the imitation term draws its minibatches from (loaded once)")
    hindsight_score_coeff: float = param(0.0, low=0.0, high=1000.0,
                                         doc="weight of the BCE of ELAI's scores against hindsight criticality "
                                             "labels of the batch's own episodes (algos/hindsight.py: how close "
                                             "each agent came in the next 6 s; target as the finetune section's "
                                             "imitation score_target), added to every actor step; acts only when "
                                             "ELAI or the encoder learns (the scores' weights); 0: off")
    gap_coeff: float = param(1.0, low=0.0, high=1000.0,
                             doc="weight of the learned gap reading's smooth-L1 regression on the batch's true "
                                 "gaps (head.learned_gaps), added to every actor step; reaches the gap net and "
                                 "the backbone parts that learn, never the head's policy layers; 0: off")
    gap_lr: float = param(0.0, low=0.0, high=1.0,
                          doc="> 0: the learned gap net (head.learned_gaps) learns in its own Adam group at this "
                              "step, held constant (a regression on fresh targets every batch, which the head's "
                              "decaying step under-fits); 0: it learns in the head's group at lr")
    gap_grad_norm: float = param(0.0, low=0.0, high=1e6,
                                 doc="> 0: clip the gap regression's gradient (gap net and learning backbone "
                                     "together) to this norm on its own, then add it to the clipped policy "
                                     "gradients, so the policy term's larger gradient cannot swamp it in the "
                                     "backbone; 0: it is clipped inside the head's and the backbone's groups")
    unsafe_lane_coeff: float = param(0.0, low=0.0, high=1000.0,
                                     doc="weight of −log(1 − P(a change into a side lane the lane-safety rule "
                                         "calls unsafe on the scene's true gaps)) on the batch's states, added to "
                                         "every actor step (a lane-change head): the rule is a training target, "
                                         "never part of what is executed or read; 0: off")
    gamma: float = param(0.99, low=0.0, high=1.0,
                         doc="discount per 0.5 s decision: ~50 s horizon, longer than any episode")
    gae_lambda: float = param(0.95, low=0.0, high=1.0, doc="standard GAE bias/variance trade-off")
    clip_epsilon: float = param(0.2, low=0.0, high=1.0, doc="PPO's usual trust region on the ratio")
    entropy_coeff: float = param(0.0, low=0.0, high=1.0,
                                 doc="off: σ is learned with its own rate and the prior KL keeps it from collapsing")
    kl_coeff: float = param(0.01, low=0.0, high=100.0,
                            doc="weight of KL(π ‖ π_pretrained) over what is executed (mode and refinement)")
    kl_target: float = param(0.0, low=0.0, high=100.0,
                             doc="> 0: adapt kl_coeff per batch (x2 above 1.5·target, /2 below target/1.5); "
                                 "0: fixed coefficient")
    epochs: int = param(4, low=1, high=100, doc="passes over each batch (cheap: the backbone is cached)")
    minibatch_size: int = param(256, low=1, high=1_000_000, doc="frames per gradient step")
    frames_per_batch: int = param(4096, low=1, high=10_000_000,
                                  doc="frames between updates; critic fits overfit below ~3k frames")
    total_frames: int = param(102_400, low=1, high=1_000_000_000, doc="total env decisions (0.5 s each)")
    max_grad_norm_actor: float = param(0.5, low=0.0, high=1e6, doc="actor gradient clipping (0: measure only)")
    max_grad_norm_critic: float = param(1.0, low=0.0, high=1e6, doc="critic gradient clipping, separately")
    normalize_returns: bool = param(True, doc="divide rewards by the running std of the discounted return")
    critic_warmup_iters: int = param(1, low=0, high=1_000_000,
                                     doc="first batches fit only the critic, on Monte-Carlo returns of the "
                                         "pretrained policy (its GAE is noise until then)")
    critic_warmup_epochs: int = param(20, low=1, high=1000, doc="epochs over each critic warm-up batch")
    eval_every: int = param(5, low=0, high=1_000_000,
                            doc="iterations between held-out evaluations of the deterministic and the "
                                "stochastic policy (0: only at the end)")
    eval_episodes: int = param(4, low=1, high=1000, doc="episodes per scenario in each of those evaluations")
    num_envs: int = param(4, low=1, high=4096,
                          doc="envs stepped in parallel (split across workers); one batched forward serves all")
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
        if self.unsafe_lane_coeff > 0 and not self.head.lane_change:  # it shapes the lane choice only
            raise ConfigError(f"ppo: unsafe_lane_coeff={self.unsafe_lane_coeff} needs head.lane_change=true")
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
