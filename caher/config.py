"""Typed configuration: every run is fully described by one :class:`Config`.

The dataclasses are registered with Hydra's ConfigStore by :func:`register`, so an unknown key or a
value of the wrong type fails at start-up. Algorithm presets live in ``experiments/conf/algo/*.yaml``
and only set fields defined here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Optional

from omegaconf import MISSING

from .identity import DEFAULT_TRACKING_URI


class Device(str, Enum):
    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


class Learner(str, Enum):
    td3 = "td3"
    ddpg = "ddpg"
    ppo = "ppo"  # on-policy learner of GAIL: only impl=gail runs it (caher.algos.check_learner)


class Precision(str, Enum):
    fp32 = "fp32"
    bf16 = "bf16"


class Ranking(str, Enum):
    joint = "joint"  # one dense ranking over R u D (eq. 9 normalises over all stored trajectories)
    per_part = "per_part"  # each part (agent R, demos D) ranked on its own (Zhao & Tresp's code has one part)


class TargetUpdate(str, Enum):
    delayed = "delayed"  # polyak step after every delayed actor update (Algorithm 1, line 26; TD3)
    cycle = "cycle"  # one polyak step after each cycle's updates (the HER code's update_target_net)


class Quality(str, Enum):
    high = "high"
    low = "low"


@dataclass
class TaskConfig:
    """Which goal env to train on. ``name`` is a short alias; ``env_id`` is what is built."""

    name: str = "push"
    env_id: str = "FetchPush-v4"
    max_episode_steps: int = 50


@dataclass
class ReplayConfig:
    capacity: int = 100_000  # in transitions
    her: bool = True  # HER 'future' relabelling
    relabel_prob: float = 0.8  # = 1 - 1/(1+k) with k = 4


@dataclass
class CaherConfig:
    """The CAHER parts of the method (the paper's "Curious and Aggressive Hindsight Experience Replay":
    curiosity by complementary density, eq. 9-10; aggressive hindsight rewards, eq. 12)."""

    curiosity: bool = False  # rank-based trajectory sampling by complementary density
    lambda_h: float = 1.0  # hindsight reward weight; 1.0 = plain HER, paper uses 0.5
    density_model: str = "bayesian"  # "bayesian" (BayesianGaussianMixture) or "gmm" (GaussianMixture)
    n_components: int = 3
    # sklearn covariance_type. "diag", not the sklearn default "full": with full covariances an
    # isolated trajectory gets a collapsed component of its own and so the *highest* density,
    # the opposite of what curiosity needs (tests/test_density.py shows it).
    covariance: str = "diag"
    # Trajectories used per refit (random subset of the fitted buffers).
    max_fit_trajectories: int = 2000
    # Fit the density model on demo trajectories too (and on demos alone before the first epoch
    # ends). False = Algorithm 1, line 27: fit on the agent buffer R only; demos are still scored
    # by that model and sampled by rank. Until the first refit every trajectory has rank 1 (uniform).
    fit_demos: bool = False
    # How the ranks of agent (R) and demo (D) trajectories relate: "joint" ranks them in one ranking and
    # renormalises within each part; "per_part" ranks each part on its own. Either way each part's share of
    # a batch is fixed by demos.ratio (caher/density.py).
    ranking: Ranking = Ranking.joint


@dataclass
class ActorConfig:
    action_l2: float = 0.0  # lambda of the action loss, lambda * mean(pi(s)^2)
    # Beyond the paper: behaviour cloning on the batch's demo rows, weight * mean ||pi(s) - a||^2,
    # kept only where Q(s, a) > Q(s, pi(s)) when bc_qfilter (Nair et al. 2018). 0 = off.
    bc_weight: float = 0.0
    bc_qfilter: bool = True


@dataclass
class AgentConfig:
    learner: Learner = Learner.td3
    hidden: int = 256
    layers: int = 3
    lr_actor: float = 1e-3
    lr_critic: float = 1e-3
    gamma: float = 0.98
    batch_size: int = 256
    tau: float = 0.05  # polyak step: target <- tau * online + (1 - tau) * target
    # When the polyak step is taken: "delayed" after every policy_delay-th critic update (Algorithm 1,
    # line 26; TD3 uses tau 0.005 there), "cycle" once after each cycle's updates (the HER code: polyak
    # 0.95, i.e. tau 0.05, once per 40 updates).
    target_update: TargetUpdate = TargetUpdate.delayed
    policy_delay: int = 2  # TD3: actor and targets updated every `policy_delay` critic updates
    target_noise: float = 0.2  # TD3 target policy smoothing std
    target_noise_clip: float = 0.5
    clip_return: bool = True  # clip TD targets to [-1/(1-gamma), 0]
    expl_noise: float = 0.2  # Gaussian exploration noise std (actions in [-1, 1])
    random_eps: float = 0.3  # probability of a uniformly random action while collecting
    norm_clip: float = 5.0
    norm_eps: float = 0.01
    obs_clip: float = 200.0
    weight_decay: float = 0.0  # L2 regularisation of the critic (DDPGfD uses it)
    # "fp32", or "bf16": mixed precision for the hidden layers (see caher.networks); several
    # times faster matmuls on CPUs with AMX/AVX512-BF16 and on recent GPUs.
    precision: Precision = Precision.fp32


@dataclass
class DemoConfig:
    """Demonstrations replayed beside the agent's experience (Algorithm 1, lines 2 and 15-16; the
    paper's 2000 demos at 1:1, Tables 1-2, Figures 6-13). ``count: 0`` means no demos."""

    count: int = 0
    quality: Quality = Quality.high
    ratio: str = "1:1"  # demo:agent transitions per batch
    relabel: bool = True  # HER relabels demo transitions too (when replay.her is on)
    path: Optional[str] = None  # a demo file (.npz, must exist) or a Minari dataset (id or folder; caher/demos/minari_io.py)
    data_dir: str = "${oc.env:CAHER_DATA,data}"  # cache for standard sets


@dataclass
class TrainConfig:
    epochs: int = 20
    episodes_per_epoch: int = 100
    n_envs: int = 2  # episodes collected side by side per cycle
    # Gradient updates after each cycle of n_envs episodes. 100 = one update per env step (as
    # Stable-Baselines3's default); the paper does not say, the original HER code did 40 (0.4 per
    # step), which learned Push less per epoch (epoch 3: 0.57 against 0.80, 3 seeds, earlier
    # high-quality demo sets) but more per wall second here (see README, Benchmarks).
    updates_per_cycle: int = 100
    eval_episodes: int = 10
    # Evaluations an epoch: 1 = at the epoch's end (its success rate, the paper's curves); E > 1 adds E - 1
    # readings between its cycles, every 1/E of the epoch's env steps, each of eval_episodes episodes of their
    # own seeds (logged with the epoch as eval/mid<i>/success_rate and eval/mid<i>/env_steps). They read the
    # env steps to a success threshold E times as finely; training and every epoch metric stay the same.
    evals_per_epoch: int = 1
    ema_beta: float = 0.9  # eq. 20 of the paper
    checkpoint_every: int = 1  # epochs
    progress: bool = True
    # Intra-op threads for updates: 0 = auto (measure 1 and 2 threads and use the faster, see
    # caher.trainer.ThreadTuner; 2 is ~1.5x faster on an idle 2-core machine, far slower when
    # another process uses the second core); N > 0 = fixed.
    torch_threads: int = 0
    # How the n_envs episodes of a cycle are collected: "inline" (lock step in this process),
    # "process" (whole episodes in one worker process per core, see caher.collect), "sync"/"async"
    # (Gymnasium SyncVectorEnv/AsyncVectorEnv, stepped from here), or "auto" (process when
    # n_envs > 1, there are several cores and the algo has a deterministic actor; else inline).
    # Trajectories are identical in every mode.
    vector_env: str = "auto"
    # Seeds trained together in this process (caher/stacked.py, docs/stacked.md): seeds seed .. seed+K-1,
    # their networks stacked so one optimiser step updates all K; each keeps its own replay, normalisers,
    # curiosity model, generators, run dir (run_dir/s<seed>, or run_dir with {seed} formatted) and MLflow
    # run. 1 = one seed, as before. impl=core only.
    seeds_per_process: int = 1


@dataclass
class MlflowConfig:
    enabled: bool = True
    tracking_uri: str = DEFAULT_TRACKING_URI
    experiment: str = "caher"
    run_name: Optional[str] = None


@dataclass
class SweepInfo:
    """Set by ``caher-sweep``: where a run sits in the paper's experiments (MLflow tags, see
    ``caher.tracking.run_tags``). Empty for a run started by hand."""

    experiments: str = ""  # every experiment whose grid holds this run's cell, comma-separated
    profile: str = ""  # the sweep profile: smoke | quick | curves | long | paper | one of a defs_dir


@dataclass
class Config:
    algo: str = MISSING  # name of the preset in experiments/conf/algo
    # Implementation: core | ddpgfd | gail | one of your own (the registry caher.algos.IMPLS); core and ddpgfd run agent.learner td3 or
    # ddpg, gail runs ppo; any other pair fails at start (caher.algos.check_learner).
    impl: str = "core"
    # Modules imported before the algorithm is built: a class of your own joins the registry there with
    # @caher.algos.register("name") and runs with impl=name (docs/usage.md, "Your own method").
    plugins: list[str] = field(default_factory=list)
    task: TaskConfig = field(default_factory=TaskConfig)
    seed: int = 0
    device: Device = Device.auto
    agent: AgentConfig = field(default_factory=AgentConfig)
    actor: ActorConfig = field(default_factory=ActorConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    caher: CaherConfig = field(default_factory=CaherConfig)
    demos: DemoConfig = field(default_factory=DemoConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    mlflow: MlflowConfig = field(default_factory=MlflowConfig)
    sweep: SweepInfo = field(default_factory=SweepInfo)
    # Baseline-specific settings live under `extra` so the core schema stays small; each baseline
    # validates its own keys (see baselines/).
    extra: dict[str, Any] = field(default_factory=dict)
    resume: Optional[str] = None  # run dir of a run to continue
    # A finished run of the same config and seed (K > 1: the folder of its s<seed> dirs) that this new run goes on
    # from: its checkpoint, and its epochs' metrics copied into this run's MLflow run (caher.trainer, SeedRun.open)
    extend_from: Optional[str] = None
    run_dir: Optional[str] = None  # set by the app to Hydra's run dir; else ./runs/<time>


def register() -> None:
    """Register the schema with Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="schema", node=Config)  # the task group's files are typed by Config.task
