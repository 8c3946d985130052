from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class RunState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RUN_STATE_UNSPECIFIED: _ClassVar[RunState]
    RUN_STATE_RUNNING: _ClassVar[RunState]
    RUN_STATE_COMPLETED: _ClassVar[RunState]
    RUN_STATE_STOPPED: _ClassVar[RunState]
    RUN_STATE_FAILED: _ClassVar[RunState]
RUN_STATE_UNSPECIFIED: RunState
RUN_STATE_RUNNING: RunState
RUN_STATE_COMPLETED: RunState
RUN_STATE_STOPPED: RunState
RUN_STATE_FAILED: RunState

class HostMessage(_message.Message):
    __slots__ = ("hello", "frames", "actor_exited", "heartbeat")
    HELLO_FIELD_NUMBER: _ClassVar[int]
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    ACTOR_EXITED_FIELD_NUMBER: _ClassVar[int]
    HEARTBEAT_FIELD_NUMBER: _ClassVar[int]
    hello: HostHello
    frames: FrameBatch
    actor_exited: HostActorExited
    heartbeat: HostHeartbeat
    def __init__(self, hello: _Optional[_Union[HostHello, _Mapping]] = ..., frames: _Optional[_Union[FrameBatch, _Mapping]] = ..., actor_exited: _Optional[_Union[HostActorExited, _Mapping]] = ..., heartbeat: _Optional[_Union[HostHeartbeat, _Mapping]] = ...) -> None: ...

class HostHello(_message.Message):
    __slots__ = ("name", "actors", "build", "wire_version", "run_id")
    NAME_FIELD_NUMBER: _ClassVar[int]
    ACTORS_FIELD_NUMBER: _ClassVar[int]
    BUILD_FIELD_NUMBER: _ClassVar[int]
    WIRE_VERSION_FIELD_NUMBER: _ClassVar[int]
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    name: str
    actors: int
    build: str
    wire_version: int
    run_id: str
    def __init__(self, name: _Optional[str] = ..., actors: _Optional[int] = ..., build: _Optional[str] = ..., wire_version: _Optional[int] = ..., run_id: _Optional[str] = ...) -> None: ...

class FrameBatch(_message.Message):
    __slots__ = ("frames",)
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    frames: _containers.RepeatedCompositeFieldContainer[RelayedFrame]
    def __init__(self, frames: _Optional[_Iterable[_Union[RelayedFrame, _Mapping]]] = ...) -> None: ...

class RelayedFrame(_message.Message):
    __slots__ = ("header", "payload")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_FIELD_NUMBER: _ClassVar[int]
    header: bytes
    payload: bytes
    def __init__(self, header: _Optional[bytes] = ..., payload: _Optional[bytes] = ...) -> None: ...

class HostActorExited(_message.Message):
    __slots__ = ("actor_id", "incarnation", "exit")
    ACTOR_ID_FIELD_NUMBER: _ClassVar[int]
    INCARNATION_FIELD_NUMBER: _ClassVar[int]
    EXIT_FIELD_NUMBER: _ClassVar[int]
    actor_id: int
    incarnation: int
    exit: str
    def __init__(self, actor_id: _Optional[int] = ..., incarnation: _Optional[int] = ..., exit: _Optional[str] = ...) -> None: ...

class HostHeartbeat(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class HostCommand(_message.Message):
    __slots__ = ("welcome", "assign", "weights", "heartbeat", "run_ended")
    WELCOME_FIELD_NUMBER: _ClassVar[int]
    ASSIGN_FIELD_NUMBER: _ClassVar[int]
    WEIGHTS_FIELD_NUMBER: _ClassVar[int]
    HEARTBEAT_FIELD_NUMBER: _ClassVar[int]
    RUN_ENDED_FIELD_NUMBER: _ClassVar[int]
    welcome: HostWelcome
    assign: HostAssign
    weights: RelayedWeights
    heartbeat: HostHeartbeat
    run_ended: HostRunEnded
    def __init__(self, welcome: _Optional[_Union[HostWelcome, _Mapping]] = ..., assign: _Optional[_Union[HostAssign, _Mapping]] = ..., weights: _Optional[_Union[RelayedWeights, _Mapping]] = ..., heartbeat: _Optional[_Union[HostHeartbeat, _Mapping]] = ..., run_ended: _Optional[_Union[HostRunEnded, _Mapping]] = ...) -> None: ...

class HostWelcome(_message.Message):
    __slots__ = ("run_id", "config_toml", "skills", "host_timeout_ms")
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    CONFIG_TOML_FIELD_NUMBER: _ClassVar[int]
    SKILLS_FIELD_NUMBER: _ClassVar[int]
    HOST_TIMEOUT_MS_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    config_toml: str
    skills: bytes
    host_timeout_ms: int
    def __init__(self, run_id: _Optional[str] = ..., config_toml: _Optional[str] = ..., skills: _Optional[bytes] = ..., host_timeout_ms: _Optional[int] = ...) -> None: ...

class HostAssign(_message.Message):
    __slots__ = ("actors",)
    ACTORS_FIELD_NUMBER: _ClassVar[int]
    actors: _containers.RepeatedCompositeFieldContainer[HostActor]
    def __init__(self, actors: _Optional[_Iterable[_Union[HostActor, _Mapping]]] = ...) -> None: ...

class HostActor(_message.Message):
    __slots__ = ("actor_id", "incarnation")
    ACTOR_ID_FIELD_NUMBER: _ClassVar[int]
    INCARNATION_FIELD_NUMBER: _ClassVar[int]
    actor_id: int
    incarnation: int
    def __init__(self, actor_id: _Optional[int] = ..., incarnation: _Optional[int] = ...) -> None: ...

class RelayedWeights(_message.Message):
    __slots__ = ("header", "blob")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    BLOB_FIELD_NUMBER: _ClassVar[int]
    header: bytes
    blob: bytes
    def __init__(self, header: _Optional[bytes] = ..., blob: _Optional[bytes] = ...) -> None: ...

class HostRunEnded(_message.Message):
    __slots__ = ("reason",)
    REASON_FIELD_NUMBER: _ClassVar[int]
    reason: str
    def __init__(self, reason: _Optional[str] = ...) -> None: ...

class ListHostsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListHostsResponse(_message.Message):
    __slots__ = ("hosts",)
    HOSTS_FIELD_NUMBER: _ClassVar[int]
    hosts: _containers.RepeatedCompositeFieldContainer[HostStatus]
    def __init__(self, hosts: _Optional[_Iterable[_Union[HostStatus, _Mapping]]] = ...) -> None: ...

class HostStatus(_message.Message):
    __slots__ = ("name", "address", "run_id", "actors_offered", "actor_ids", "connected", "frames_relayed", "weights_sent", "connections", "frames_dropped", "last_drop")
    NAME_FIELD_NUMBER: _ClassVar[int]
    ADDRESS_FIELD_NUMBER: _ClassVar[int]
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    ACTORS_OFFERED_FIELD_NUMBER: _ClassVar[int]
    ACTOR_IDS_FIELD_NUMBER: _ClassVar[int]
    CONNECTED_FIELD_NUMBER: _ClassVar[int]
    FRAMES_RELAYED_FIELD_NUMBER: _ClassVar[int]
    WEIGHTS_SENT_FIELD_NUMBER: _ClassVar[int]
    CONNECTIONS_FIELD_NUMBER: _ClassVar[int]
    FRAMES_DROPPED_FIELD_NUMBER: _ClassVar[int]
    LAST_DROP_FIELD_NUMBER: _ClassVar[int]
    name: str
    address: str
    run_id: str
    actors_offered: int
    actor_ids: _containers.RepeatedScalarFieldContainer[int]
    connected: bool
    frames_relayed: int
    weights_sent: int
    connections: int
    frames_dropped: int
    last_drop: str
    def __init__(self, name: _Optional[str] = ..., address: _Optional[str] = ..., run_id: _Optional[str] = ..., actors_offered: _Optional[int] = ..., actor_ids: _Optional[_Iterable[int]] = ..., connected: _Optional[bool] = ..., frames_relayed: _Optional[int] = ..., weights_sent: _Optional[int] = ..., connections: _Optional[int] = ..., frames_dropped: _Optional[int] = ..., last_drop: _Optional[str] = ...) -> None: ...

class RunSpec(_message.Message):
    __slots__ = ("task", "algo", "actors", "envs_per_actor", "epochs", "steps_per_epoch", "seed", "run_dir", "run_id", "segment_steps", "ppo", "variant", "skills", "dsr", "learner_threads", "actor_patience_s", "keep_checkpoints", "hippo", "env", "tensorboard_images", "max_actors", "dapg", "preset", "sac")
    TASK_FIELD_NUMBER: _ClassVar[int]
    ALGO_FIELD_NUMBER: _ClassVar[int]
    ACTORS_FIELD_NUMBER: _ClassVar[int]
    ENVS_PER_ACTOR_FIELD_NUMBER: _ClassVar[int]
    EPOCHS_FIELD_NUMBER: _ClassVar[int]
    STEPS_PER_EPOCH_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    RUN_DIR_FIELD_NUMBER: _ClassVar[int]
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    SEGMENT_STEPS_FIELD_NUMBER: _ClassVar[int]
    PPO_FIELD_NUMBER: _ClassVar[int]
    VARIANT_FIELD_NUMBER: _ClassVar[int]
    SKILLS_FIELD_NUMBER: _ClassVar[int]
    DSR_FIELD_NUMBER: _ClassVar[int]
    LEARNER_THREADS_FIELD_NUMBER: _ClassVar[int]
    ACTOR_PATIENCE_S_FIELD_NUMBER: _ClassVar[int]
    KEEP_CHECKPOINTS_FIELD_NUMBER: _ClassVar[int]
    HIPPO_FIELD_NUMBER: _ClassVar[int]
    ENV_FIELD_NUMBER: _ClassVar[int]
    TENSORBOARD_IMAGES_FIELD_NUMBER: _ClassVar[int]
    MAX_ACTORS_FIELD_NUMBER: _ClassVar[int]
    DAPG_FIELD_NUMBER: _ClassVar[int]
    PRESET_FIELD_NUMBER: _ClassVar[int]
    SAC_FIELD_NUMBER: _ClassVar[int]
    task: str
    algo: str
    actors: int
    envs_per_actor: int
    epochs: int
    steps_per_epoch: int
    seed: int
    run_dir: str
    run_id: str
    segment_steps: int
    ppo: PpoOverrides
    variant: str
    skills: str
    dsr: DsrOverrides
    learner_threads: int
    actor_patience_s: float
    keep_checkpoints: int
    hippo: HippoOverrides
    env: EnvOverrides
    tensorboard_images: int
    max_actors: int
    dapg: DapgOverrides
    preset: str
    sac: SacOverrides
    def __init__(self, task: _Optional[str] = ..., algo: _Optional[str] = ..., actors: _Optional[int] = ..., envs_per_actor: _Optional[int] = ..., epochs: _Optional[int] = ..., steps_per_epoch: _Optional[int] = ..., seed: _Optional[int] = ..., run_dir: _Optional[str] = ..., run_id: _Optional[str] = ..., segment_steps: _Optional[int] = ..., ppo: _Optional[_Union[PpoOverrides, _Mapping]] = ..., variant: _Optional[str] = ..., skills: _Optional[str] = ..., dsr: _Optional[_Union[DsrOverrides, _Mapping]] = ..., learner_threads: _Optional[int] = ..., actor_patience_s: _Optional[float] = ..., keep_checkpoints: _Optional[int] = ..., hippo: _Optional[_Union[HippoOverrides, _Mapping]] = ..., env: _Optional[_Union[EnvOverrides, _Mapping]] = ..., tensorboard_images: _Optional[int] = ..., max_actors: _Optional[int] = ..., dapg: _Optional[_Union[DapgOverrides, _Mapping]] = ..., preset: _Optional[str] = ..., sac: _Optional[_Union[SacOverrides, _Mapping]] = ...) -> None: ...

class EnvOverrides(_message.Message):
    __slots__ = ("table_friction", "object_friction", "object_density", "step_s", "substeps", "max_steps", "max_speed", "fingers_locked", "obs_noise", "randomize", "object_half", "ceiling", "mass_scale", "inertia_scale", "joint_damping", "apples", "bombs", "activity_range", "action_repeat", "floor_friction", "scaled_bodies", "damped_joints")
    TABLE_FRICTION_FIELD_NUMBER: _ClassVar[int]
    OBJECT_FRICTION_FIELD_NUMBER: _ClassVar[int]
    OBJECT_DENSITY_FIELD_NUMBER: _ClassVar[int]
    STEP_S_FIELD_NUMBER: _ClassVar[int]
    SUBSTEPS_FIELD_NUMBER: _ClassVar[int]
    MAX_STEPS_FIELD_NUMBER: _ClassVar[int]
    MAX_SPEED_FIELD_NUMBER: _ClassVar[int]
    FINGERS_LOCKED_FIELD_NUMBER: _ClassVar[int]
    OBS_NOISE_FIELD_NUMBER: _ClassVar[int]
    RANDOMIZE_FIELD_NUMBER: _ClassVar[int]
    OBJECT_HALF_FIELD_NUMBER: _ClassVar[int]
    CEILING_FIELD_NUMBER: _ClassVar[int]
    MASS_SCALE_FIELD_NUMBER: _ClassVar[int]
    INERTIA_SCALE_FIELD_NUMBER: _ClassVar[int]
    JOINT_DAMPING_FIELD_NUMBER: _ClassVar[int]
    APPLES_FIELD_NUMBER: _ClassVar[int]
    BOMBS_FIELD_NUMBER: _ClassVar[int]
    ACTIVITY_RANGE_FIELD_NUMBER: _ClassVar[int]
    ACTION_REPEAT_FIELD_NUMBER: _ClassVar[int]
    FLOOR_FRICTION_FIELD_NUMBER: _ClassVar[int]
    SCALED_BODIES_FIELD_NUMBER: _ClassVar[int]
    DAMPED_JOINTS_FIELD_NUMBER: _ClassVar[int]
    table_friction: float
    object_friction: float
    object_density: float
    step_s: float
    substeps: int
    max_steps: int
    max_speed: float
    fingers_locked: bool
    obs_noise: float
    randomize: EnvRandomize
    object_half: float
    ceiling: float
    mass_scale: float
    inertia_scale: float
    joint_damping: float
    apples: int
    bombs: int
    activity_range: float
    action_repeat: int
    floor_friction: float
    scaled_bodies: int
    damped_joints: int
    def __init__(self, table_friction: _Optional[float] = ..., object_friction: _Optional[float] = ..., object_density: _Optional[float] = ..., step_s: _Optional[float] = ..., substeps: _Optional[int] = ..., max_steps: _Optional[int] = ..., max_speed: _Optional[float] = ..., fingers_locked: _Optional[bool] = ..., obs_noise: _Optional[float] = ..., randomize: _Optional[_Union[EnvRandomize, _Mapping]] = ..., object_half: _Optional[float] = ..., ceiling: _Optional[float] = ..., mass_scale: _Optional[float] = ..., inertia_scale: _Optional[float] = ..., joint_damping: _Optional[float] = ..., apples: _Optional[int] = ..., bombs: _Optional[int] = ..., activity_range: _Optional[float] = ..., action_repeat: _Optional[int] = ..., floor_friction: _Optional[float] = ..., scaled_bodies: _Optional[int] = ..., damped_joints: _Optional[int] = ...) -> None: ...

class EnvRandomize(_message.Message):
    __slots__ = ("table_friction", "object_friction", "object_density", "max_speed", "obs_noise", "object_half", "mass_scale", "inertia_scale", "joint_damping", "floor_friction")
    TABLE_FRICTION_FIELD_NUMBER: _ClassVar[int]
    OBJECT_FRICTION_FIELD_NUMBER: _ClassVar[int]
    OBJECT_DENSITY_FIELD_NUMBER: _ClassVar[int]
    MAX_SPEED_FIELD_NUMBER: _ClassVar[int]
    OBS_NOISE_FIELD_NUMBER: _ClassVar[int]
    OBJECT_HALF_FIELD_NUMBER: _ClassVar[int]
    MASS_SCALE_FIELD_NUMBER: _ClassVar[int]
    INERTIA_SCALE_FIELD_NUMBER: _ClassVar[int]
    JOINT_DAMPING_FIELD_NUMBER: _ClassVar[int]
    FLOOR_FRICTION_FIELD_NUMBER: _ClassVar[int]
    table_friction: _containers.RepeatedScalarFieldContainer[float]
    object_friction: _containers.RepeatedScalarFieldContainer[float]
    object_density: _containers.RepeatedScalarFieldContainer[float]
    max_speed: _containers.RepeatedScalarFieldContainer[float]
    obs_noise: _containers.RepeatedScalarFieldContainer[float]
    object_half: _containers.RepeatedScalarFieldContainer[float]
    mass_scale: _containers.RepeatedScalarFieldContainer[float]
    inertia_scale: _containers.RepeatedScalarFieldContainer[float]
    joint_damping: _containers.RepeatedScalarFieldContainer[float]
    floor_friction: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, table_friction: _Optional[_Iterable[float]] = ..., object_friction: _Optional[_Iterable[float]] = ..., object_density: _Optional[_Iterable[float]] = ..., max_speed: _Optional[_Iterable[float]] = ..., obs_noise: _Optional[_Iterable[float]] = ..., object_half: _Optional[_Iterable[float]] = ..., mass_scale: _Optional[_Iterable[float]] = ..., inertia_scale: _Optional[_Iterable[float]] = ..., joint_damping: _Optional[_Iterable[float]] = ..., floor_friction: _Optional[_Iterable[float]] = ...) -> None: ...

class HippoOverrides(_message.Message):
    __slots__ = ("latents", "random_period", "min_period", "max_period", "period", "clip", "learning_rate", "skill_learning_rate", "update_epochs", "minibatches", "gamma", "manager_hidden", "skill_hidden", "baseline_hidden", "skill_init_log_std", "bottleneck", "gae_lambda", "value_coef", "max_grad_norm", "skill_baseline")
    LATENTS_FIELD_NUMBER: _ClassVar[int]
    RANDOM_PERIOD_FIELD_NUMBER: _ClassVar[int]
    MIN_PERIOD_FIELD_NUMBER: _ClassVar[int]
    MAX_PERIOD_FIELD_NUMBER: _ClassVar[int]
    PERIOD_FIELD_NUMBER: _ClassVar[int]
    CLIP_FIELD_NUMBER: _ClassVar[int]
    LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    SKILL_LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    UPDATE_EPOCHS_FIELD_NUMBER: _ClassVar[int]
    MINIBATCHES_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    MANAGER_HIDDEN_FIELD_NUMBER: _ClassVar[int]
    SKILL_HIDDEN_FIELD_NUMBER: _ClassVar[int]
    BASELINE_HIDDEN_FIELD_NUMBER: _ClassVar[int]
    SKILL_INIT_LOG_STD_FIELD_NUMBER: _ClassVar[int]
    BOTTLENECK_FIELD_NUMBER: _ClassVar[int]
    GAE_LAMBDA_FIELD_NUMBER: _ClassVar[int]
    VALUE_COEF_FIELD_NUMBER: _ClassVar[int]
    MAX_GRAD_NORM_FIELD_NUMBER: _ClassVar[int]
    SKILL_BASELINE_FIELD_NUMBER: _ClassVar[int]
    latents: int
    random_period: bool
    min_period: int
    max_period: int
    period: int
    clip: float
    learning_rate: float
    skill_learning_rate: float
    update_epochs: int
    minibatches: int
    gamma: float
    manager_hidden: int
    skill_hidden: int
    baseline_hidden: int
    skill_init_log_std: float
    bottleneck: bool
    gae_lambda: float
    value_coef: float
    max_grad_norm: float
    skill_baseline: bool
    def __init__(self, latents: _Optional[int] = ..., random_period: _Optional[bool] = ..., min_period: _Optional[int] = ..., max_period: _Optional[int] = ..., period: _Optional[int] = ..., clip: _Optional[float] = ..., learning_rate: _Optional[float] = ..., skill_learning_rate: _Optional[float] = ..., update_epochs: _Optional[int] = ..., minibatches: _Optional[int] = ..., gamma: _Optional[float] = ..., manager_hidden: _Optional[int] = ..., skill_hidden: _Optional[int] = ..., baseline_hidden: _Optional[int] = ..., skill_init_log_std: _Optional[float] = ..., bottleneck: _Optional[bool] = ..., gae_lambda: _Optional[float] = ..., value_coef: _Optional[float] = ..., max_grad_norm: _Optional[float] = ..., skill_baseline: _Optional[bool] = ...) -> None: ...

class DsrOverrides(_message.Message):
    __slots__ = ("skill_objective", "alpha_max", "rnd_k", "rnd_c", "rnd_rounds", "rnd_learning_rate", "reskill_k", "reskill_c", "reskill_workers", "spirl_target_kl", "spirl_kl_coef", "high_minibatches", "high_target_kl", "critic_warmup_epochs", "low_init_log_std", "reference_horizon")
    SKILL_OBJECTIVE_FIELD_NUMBER: _ClassVar[int]
    ALPHA_MAX_FIELD_NUMBER: _ClassVar[int]
    RND_K_FIELD_NUMBER: _ClassVar[int]
    RND_C_FIELD_NUMBER: _ClassVar[int]
    RND_ROUNDS_FIELD_NUMBER: _ClassVar[int]
    RND_LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    RESKILL_K_FIELD_NUMBER: _ClassVar[int]
    RESKILL_C_FIELD_NUMBER: _ClassVar[int]
    RESKILL_WORKERS_FIELD_NUMBER: _ClassVar[int]
    SPIRL_TARGET_KL_FIELD_NUMBER: _ClassVar[int]
    SPIRL_KL_COEF_FIELD_NUMBER: _ClassVar[int]
    HIGH_MINIBATCHES_FIELD_NUMBER: _ClassVar[int]
    HIGH_TARGET_KL_FIELD_NUMBER: _ClassVar[int]
    CRITIC_WARMUP_EPOCHS_FIELD_NUMBER: _ClassVar[int]
    LOW_INIT_LOG_STD_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_HORIZON_FIELD_NUMBER: _ClassVar[int]
    skill_objective: str
    alpha_max: float
    rnd_k: float
    rnd_c: float
    rnd_rounds: int
    rnd_learning_rate: float
    reskill_k: float
    reskill_c: float
    reskill_workers: int
    spirl_target_kl: float
    spirl_kl_coef: float
    high_minibatches: int
    high_target_kl: float
    critic_warmup_epochs: int
    low_init_log_std: float
    reference_horizon: int
    def __init__(self, skill_objective: _Optional[str] = ..., alpha_max: _Optional[float] = ..., rnd_k: _Optional[float] = ..., rnd_c: _Optional[float] = ..., rnd_rounds: _Optional[int] = ..., rnd_learning_rate: _Optional[float] = ..., reskill_k: _Optional[float] = ..., reskill_c: _Optional[float] = ..., reskill_workers: _Optional[int] = ..., spirl_target_kl: _Optional[float] = ..., spirl_kl_coef: _Optional[float] = ..., high_minibatches: _Optional[int] = ..., high_target_kl: _Optional[float] = ..., critic_warmup_epochs: _Optional[int] = ..., low_init_log_std: _Optional[float] = ..., reference_horizon: _Optional[int] = ...) -> None: ...

class PpoOverrides(_message.Message):
    __slots__ = ("learning_rate", "clip", "gamma", "gae_lambda", "entropy_coef", "value_coef", "update_epochs", "minibatches", "max_grad_norm", "target_kl", "hidden", "second_hidden", "value_hidden")
    LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    CLIP_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    GAE_LAMBDA_FIELD_NUMBER: _ClassVar[int]
    ENTROPY_COEF_FIELD_NUMBER: _ClassVar[int]
    VALUE_COEF_FIELD_NUMBER: _ClassVar[int]
    UPDATE_EPOCHS_FIELD_NUMBER: _ClassVar[int]
    MINIBATCHES_FIELD_NUMBER: _ClassVar[int]
    MAX_GRAD_NORM_FIELD_NUMBER: _ClassVar[int]
    TARGET_KL_FIELD_NUMBER: _ClassVar[int]
    HIDDEN_FIELD_NUMBER: _ClassVar[int]
    SECOND_HIDDEN_FIELD_NUMBER: _ClassVar[int]
    VALUE_HIDDEN_FIELD_NUMBER: _ClassVar[int]
    learning_rate: float
    clip: float
    gamma: float
    gae_lambda: float
    entropy_coef: float
    value_coef: float
    update_epochs: int
    minibatches: int
    max_grad_norm: float
    target_kl: float
    hidden: int
    second_hidden: int
    value_hidden: int
    def __init__(self, learning_rate: _Optional[float] = ..., clip: _Optional[float] = ..., gamma: _Optional[float] = ..., gae_lambda: _Optional[float] = ..., entropy_coef: _Optional[float] = ..., value_coef: _Optional[float] = ..., update_epochs: _Optional[int] = ..., minibatches: _Optional[int] = ..., max_grad_norm: _Optional[float] = ..., target_kl: _Optional[float] = ..., hidden: _Optional[int] = ..., second_hidden: _Optional[int] = ..., value_hidden: _Optional[int] = ...) -> None: ...

class DapgOverrides(_message.Message):
    __slots__ = ("bc_weight", "bc_decay")
    BC_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    BC_DECAY_FIELD_NUMBER: _ClassVar[int]
    bc_weight: float
    bc_decay: float
    def __init__(self, bc_weight: _Optional[float] = ..., bc_decay: _Optional[float] = ...) -> None: ...

class SacOverrides(_message.Message):
    __slots__ = ("learning_rate", "gamma", "tau", "batch_size", "buffer_size", "learning_starts", "updates_per_step", "hidden", "target_entropy_per_dim", "init_alpha", "autotune", "target_divergence", "low_target_divergence", "low_log_std", "warm_start_epochs")
    LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    TAU_FIELD_NUMBER: _ClassVar[int]
    BATCH_SIZE_FIELD_NUMBER: _ClassVar[int]
    BUFFER_SIZE_FIELD_NUMBER: _ClassVar[int]
    LEARNING_STARTS_FIELD_NUMBER: _ClassVar[int]
    UPDATES_PER_STEP_FIELD_NUMBER: _ClassVar[int]
    HIDDEN_FIELD_NUMBER: _ClassVar[int]
    TARGET_ENTROPY_PER_DIM_FIELD_NUMBER: _ClassVar[int]
    INIT_ALPHA_FIELD_NUMBER: _ClassVar[int]
    AUTOTUNE_FIELD_NUMBER: _ClassVar[int]
    TARGET_DIVERGENCE_FIELD_NUMBER: _ClassVar[int]
    LOW_TARGET_DIVERGENCE_FIELD_NUMBER: _ClassVar[int]
    LOW_LOG_STD_FIELD_NUMBER: _ClassVar[int]
    WARM_START_EPOCHS_FIELD_NUMBER: _ClassVar[int]
    learning_rate: float
    gamma: float
    tau: float
    batch_size: int
    buffer_size: int
    learning_starts: int
    updates_per_step: float
    hidden: int
    target_entropy_per_dim: float
    init_alpha: float
    autotune: bool
    target_divergence: float
    low_target_divergence: float
    low_log_std: float
    warm_start_epochs: int
    def __init__(self, learning_rate: _Optional[float] = ..., gamma: _Optional[float] = ..., tau: _Optional[float] = ..., batch_size: _Optional[int] = ..., buffer_size: _Optional[int] = ..., learning_starts: _Optional[int] = ..., updates_per_step: _Optional[float] = ..., hidden: _Optional[int] = ..., target_entropy_per_dim: _Optional[float] = ..., init_alpha: _Optional[float] = ..., autotune: _Optional[bool] = ..., target_divergence: _Optional[float] = ..., low_target_divergence: _Optional[float] = ..., low_log_std: _Optional[float] = ..., warm_start_epochs: _Optional[int] = ...) -> None: ...

class StartRunRequest(_message.Message):
    __slots__ = ("spec",)
    SPEC_FIELD_NUMBER: _ClassVar[int]
    spec: RunSpec
    def __init__(self, spec: _Optional[_Union[RunSpec, _Mapping]] = ...) -> None: ...

class GetRunRequest(_message.Message):
    __slots__ = ("run_id",)
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    def __init__(self, run_id: _Optional[str] = ...) -> None: ...

class ListRunsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListRunsResponse(_message.Message):
    __slots__ = ("runs",)
    RUNS_FIELD_NUMBER: _ClassVar[int]
    runs: _containers.RepeatedCompositeFieldContainer[RunStatus]
    def __init__(self, runs: _Optional[_Iterable[_Union[RunStatus, _Mapping]]] = ...) -> None: ...

class WatchRunRequest(_message.Message):
    __slots__ = ("run_id",)
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    def __init__(self, run_id: _Optional[str] = ...) -> None: ...

class StopRunRequest(_message.Message):
    __slots__ = ("run_id",)
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    def __init__(self, run_id: _Optional[str] = ...) -> None: ...

class EvaluateRequest(_message.Message):
    __slots__ = ("run_id", "checkpoint", "episodes", "seed", "variant")
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    CHECKPOINT_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    VARIANT_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    checkpoint: str
    episodes: int
    seed: int
    variant: str
    def __init__(self, run_id: _Optional[str] = ..., checkpoint: _Optional[str] = ..., episodes: _Optional[int] = ..., seed: _Optional[int] = ..., variant: _Optional[str] = ...) -> None: ...

class EvaluateResponse(_message.Message):
    __slots__ = ("checkpoint", "epoch", "episodes", "success_rate", "mean_return", "mean_length", "variant")
    CHECKPOINT_FIELD_NUMBER: _ClassVar[int]
    EPOCH_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_RATE_FIELD_NUMBER: _ClassVar[int]
    MEAN_RETURN_FIELD_NUMBER: _ClassVar[int]
    MEAN_LENGTH_FIELD_NUMBER: _ClassVar[int]
    VARIANT_FIELD_NUMBER: _ClassVar[int]
    checkpoint: str
    epoch: int
    episodes: int
    success_rate: float
    mean_return: float
    mean_length: float
    variant: str
    def __init__(self, checkpoint: _Optional[str] = ..., epoch: _Optional[int] = ..., episodes: _Optional[int] = ..., success_rate: _Optional[float] = ..., mean_return: _Optional[float] = ..., mean_length: _Optional[float] = ..., variant: _Optional[str] = ...) -> None: ...

class GetMetricsRequest(_message.Message):
    __slots__ = ("run_id", "after_epoch", "max_rows")
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    AFTER_EPOCH_FIELD_NUMBER: _ClassVar[int]
    MAX_ROWS_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    after_epoch: int
    max_rows: int
    def __init__(self, run_id: _Optional[str] = ..., after_epoch: _Optional[int] = ..., max_rows: _Optional[int] = ...) -> None: ...

class GetMetricsResponse(_message.Message):
    __slots__ = ("columns", "rows", "more")
    COLUMNS_FIELD_NUMBER: _ClassVar[int]
    ROWS_FIELD_NUMBER: _ClassVar[int]
    MORE_FIELD_NUMBER: _ClassVar[int]
    columns: _containers.RepeatedScalarFieldContainer[str]
    rows: _containers.RepeatedCompositeFieldContainer[MetricsRow]
    more: bool
    def __init__(self, columns: _Optional[_Iterable[str]] = ..., rows: _Optional[_Iterable[_Union[MetricsRow, _Mapping]]] = ..., more: _Optional[bool] = ...) -> None: ...

class MetricsRow(_message.Message):
    __slots__ = ("values",)
    VALUES_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, values: _Optional[_Iterable[float]] = ...) -> None: ...

class CheckpointRequest(_message.Message):
    __slots__ = ("run_id", "name")
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    name: str
    def __init__(self, run_id: _Optional[str] = ..., name: _Optional[str] = ...) -> None: ...

class CheckpointResponse(_message.Message):
    __slots__ = ("path", "epoch")
    PATH_FIELD_NUMBER: _ClassVar[int]
    EPOCH_FIELD_NUMBER: _ClassVar[int]
    path: str
    epoch: int
    def __init__(self, path: _Optional[str] = ..., epoch: _Optional[int] = ...) -> None: ...

class ScaleActorsRequest(_message.Message):
    __slots__ = ("run_id", "actors", "host")
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    ACTORS_FIELD_NUMBER: _ClassVar[int]
    HOST_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    actors: int
    host: str
    def __init__(self, run_id: _Optional[str] = ..., actors: _Optional[int] = ..., host: _Optional[str] = ...) -> None: ...

class ResumeRunRequest(_message.Message):
    __slots__ = ("run_dir", "actors")
    RUN_DIR_FIELD_NUMBER: _ClassVar[int]
    ACTORS_FIELD_NUMBER: _ClassVar[int]
    run_dir: str
    actors: int
    def __init__(self, run_dir: _Optional[str] = ..., actors: _Optional[int] = ...) -> None: ...

class ProcessStatus(_message.Message):
    __slots__ = ("role", "actor_id", "pid", "alive", "exit")
    ROLE_FIELD_NUMBER: _ClassVar[int]
    ACTOR_ID_FIELD_NUMBER: _ClassVar[int]
    PID_FIELD_NUMBER: _ClassVar[int]
    ALIVE_FIELD_NUMBER: _ClassVar[int]
    EXIT_FIELD_NUMBER: _ClassVar[int]
    role: str
    actor_id: int
    pid: int
    alive: bool
    exit: str
    def __init__(self, role: _Optional[str] = ..., actor_id: _Optional[int] = ..., pid: _Optional[int] = ..., alive: _Optional[bool] = ..., exit: _Optional[str] = ...) -> None: ...

class RunStatus(_message.Message):
    __slots__ = ("run_id", "state", "epoch", "epochs_total", "run_dir", "processes", "events", "last_epoch", "error", "spec", "hosts")
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    EPOCH_FIELD_NUMBER: _ClassVar[int]
    EPOCHS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    RUN_DIR_FIELD_NUMBER: _ClassVar[int]
    PROCESSES_FIELD_NUMBER: _ClassVar[int]
    EVENTS_FIELD_NUMBER: _ClassVar[int]
    LAST_EPOCH_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    SPEC_FIELD_NUMBER: _ClassVar[int]
    HOSTS_FIELD_NUMBER: _ClassVar[int]
    run_id: str
    state: RunState
    epoch: int
    epochs_total: int
    run_dir: str
    processes: _containers.RepeatedCompositeFieldContainer[ProcessStatus]
    events: _containers.RepeatedScalarFieldContainer[str]
    last_epoch: EpochMetrics
    error: str
    spec: RunSpec
    hosts: _containers.RepeatedCompositeFieldContainer[HostStatus]
    def __init__(self, run_id: _Optional[str] = ..., state: _Optional[_Union[RunState, str]] = ..., epoch: _Optional[int] = ..., epochs_total: _Optional[int] = ..., run_dir: _Optional[str] = ..., processes: _Optional[_Iterable[_Union[ProcessStatus, _Mapping]]] = ..., events: _Optional[_Iterable[str]] = ..., last_epoch: _Optional[_Union[EpochMetrics, _Mapping]] = ..., error: _Optional[str] = ..., spec: _Optional[_Union[RunSpec, _Mapping]] = ..., hosts: _Optional[_Iterable[_Union[HostStatus, _Mapping]]] = ...) -> None: ...

class EpochMetrics(_message.Message):
    __slots__ = ("epoch", "policy_version", "env_steps", "actor_reported_steps", "total_env_steps", "segments_accepted", "rejected_stale", "rejected_malformed", "episodes", "success_rate", "episodic_return", "episode_length", "scalars", "contributing_actors")
    class ScalarsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    EPOCH_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    ENV_STEPS_FIELD_NUMBER: _ClassVar[int]
    ACTOR_REPORTED_STEPS_FIELD_NUMBER: _ClassVar[int]
    TOTAL_ENV_STEPS_FIELD_NUMBER: _ClassVar[int]
    SEGMENTS_ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    REJECTED_STALE_FIELD_NUMBER: _ClassVar[int]
    REJECTED_MALFORMED_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_RATE_FIELD_NUMBER: _ClassVar[int]
    EPISODIC_RETURN_FIELD_NUMBER: _ClassVar[int]
    EPISODE_LENGTH_FIELD_NUMBER: _ClassVar[int]
    SCALARS_FIELD_NUMBER: _ClassVar[int]
    CONTRIBUTING_ACTORS_FIELD_NUMBER: _ClassVar[int]
    epoch: int
    policy_version: int
    env_steps: int
    actor_reported_steps: int
    total_env_steps: int
    segments_accepted: int
    rejected_stale: int
    rejected_malformed: int
    episodes: int
    success_rate: float
    episodic_return: float
    episode_length: float
    scalars: _containers.ScalarMap[str, float]
    contributing_actors: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, epoch: _Optional[int] = ..., policy_version: _Optional[int] = ..., env_steps: _Optional[int] = ..., actor_reported_steps: _Optional[int] = ..., total_env_steps: _Optional[int] = ..., segments_accepted: _Optional[int] = ..., rejected_stale: _Optional[int] = ..., rejected_malformed: _Optional[int] = ..., episodes: _Optional[int] = ..., success_rate: _Optional[float] = ..., episodic_return: _Optional[float] = ..., episode_length: _Optional[float] = ..., scalars: _Optional[_Mapping[str, float]] = ..., contributing_actors: _Optional[_Iterable[int]] = ...) -> None: ...

class RunEvent(_message.Message):
    __slots__ = ("epoch", "state")
    EPOCH_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    epoch: EpochMetrics
    state: RunStatus
    def __init__(self, epoch: _Optional[_Union[EpochMetrics, _Mapping]] = ..., state: _Optional[_Union[RunStatus, _Mapping]] = ...) -> None: ...
