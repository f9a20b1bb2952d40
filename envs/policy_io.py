"""Load a saved stable-baselines3 PPO model without running code from the file.

``PPO.load`` unpickles the ``:serialized:`` entries of the zip's ``data`` JSON (spaces,
schedules, classes, buffers), and a pickle can run any code. A model file is untrusted,
so :func:`load_ppo` never unpickles anything from it:

- every pickled entry of ``data`` is replaced before SB3 reads it (SB3's own
  ``custom_objects``): the spaces by the env's, the policy class by the actor-critic policy
  for that observation space, the schedules by constants (they only matter for further
  training), the rollout buffer class and the last-rollout buffers by None (rebuilt when
  training resumes);
- a pickled entry outside that list is refused, naming it;
- the weights (``policy.pth``) are read by SB3 with ``torch.load(weights_only=True)``,
  which rebuilds tensors only;
- ``policy_kwargs`` must be plain JSON (no classes), and the weights must fit the policy
  built for the env: a model trained for another observation space is an error naming it.

A model that ``offroad train`` wrote also holds ``offroad_policy.json``
(:class:`PolicySettings`): the env settings it was trained for, which ``offroad run
--driver ppo:PATH`` and ``offroad eval`` use unless told otherwise.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from offroad.mapping.config_base import Section

_MAX_DATA_BYTES = 16 * 2**20
_MAX_WEIGHTS_BYTES = 512 * 2**20
#: Pickled ``data`` entries replaced by None (rebuilt by SB3 when training resumes).
_DROPPED = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
    "rollout_buffer_class",
)
_SCHEDULES = ("lr_schedule", "clip_range", "clip_range_vf", "learning_rate")


def _serialized(item) -> bool:
    return isinstance(item, dict) and ":serialized:" in item


def read_model_data(path: Path) -> dict:
    """The ``data`` JSON of a saved SB3 model (nothing unpickled), or ``ValueError``
    naming the file for a missing file, a non-zip, a missing entry or oversized entries."""
    if not path.is_file():
        raise ValueError(f"{path}: no such model file")
    try:
        with zipfile.ZipFile(path) as z:
            infos = {i.filename: i for i in z.infolist()}
            if "data" not in infos or "policy.pth" not in infos:
                raise ValueError(
                    f"{path}: not a stable-baselines3 model (no 'data' and 'policy.pth' entries)"
                )
            if infos["data"].file_size > _MAX_DATA_BYTES:
                raise ValueError(f"{path}: entry 'data' is over {_MAX_DATA_BYTES} bytes")
            weights = sum(i.file_size for n, i in infos.items() if n.endswith(".pth"))
            if weights > _MAX_WEIGHTS_BYTES:
                raise ValueError(f"{path}: weights over {_MAX_WEIGHTS_BYTES} bytes")
            raw = z.read("data")
    except zipfile.BadZipFile:
        raise ValueError(f"{path}: not a stable-baselines3 model (not a zip file)") from None
    try:
        data = json.loads(raw)
    except (UnicodeDecodeError, ValueError):
        raise ValueError(f"{path}: entry 'data' is not JSON") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: entry 'data' is not a JSON object")
    return data


def safe_custom_objects(
    path: Path, data: dict, observation_space, action_space, settings: PolicySettings | None = None
) -> dict:
    """SB3 ``custom_objects`` that replace every pickled entry of ``data``; ``ValueError``
    naming an entry that cannot be replaced safely. ``policy_kwargs`` with classes (a
    custom feature extractor) are rebuilt from ``settings``, never read."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy, MultiInputActorCriticPolicy

    objects: dict = {
        "observation_space": observation_space,
        "action_space": action_space,
        "policy_class": (
            MultiInputActorCriticPolicy
            if isinstance(observation_space, spaces.Dict)
            else ActorCriticPolicy
        ),
    }
    for key, item in data.items():
        if key in objects or key == "policy_kwargs" or not _serialized(item):
            continue
        if key in _DROPPED:
            objects[key] = None
        elif key in _SCHEDULES:
            objects[key] = 0.0 if key == "learning_rate" else _constant
        else:
            raise ValueError(
                f"{path}: entry 'data' key {key!r} holds a pickled object, which is not "
                "loaded (it could run code)"
            )
    kwargs = data.get("policy_kwargs", {})
    if _serialized(kwargs) and settings is not None:
        from offroad.envs.policies import policy_kwargs

        objects["policy_kwargs"] = policy_kwargs(settings.features_extractor)
    elif _serialized(kwargs) or not isinstance(kwargs, dict):
        raise ValueError(
            f"{path}: policy_kwargs is a pickled object, and the model does not record the "
            f"network it was trained with ({SETTINGS_ENTRY}): it is not loaded"
        )
    return objects


def _constant(_progress: float) -> float:
    """A schedule for inference: SB3 only calls it when training."""
    return 0.0


def load_ppo(path: str | Path, observation_space, action_space):
    """A saved PPO model rebuilt for these spaces, without unpickling from the file.

    Args:
        path: The ``model.zip``, exactly as given (no suffix is added).
        observation_space: The env's observation space (the model must fit it).
        action_space: The env's action space.

    Raises:
        ValueError: naming the file, for a missing or malformed file, a pickled entry
            that cannot be replaced, or weights that do not fit the spaces.
    """
    from stable_baselines3 import PPO

    path = Path(path)
    data = read_model_data(path)
    settings = read_policy_settings(path)
    objects = safe_custom_objects(path, data, observation_space, action_space, settings)
    try:
        return PPO.load(path, device="cpu", custom_objects=objects)
    except RuntimeError as exc:  # load_state_dict: missing keys or shape mismatches
        first = str(exc).strip().splitlines()
        reason = first[1].strip() if len(first) > 1 else (first[0] if first else "")
        raise ValueError(
            f"{path}: the weights do not fit this env's observation and action spaces "
            f"(trained for another mode or crop?): {reason[:200]}"
        ) from None
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a loadable PPO model ({exc})") from None


def export_policy(src: str | Path, dst: str | Path, observation_space, action_space) -> Path:
    """A small copy of a saved model for driving: the weights and the settings it was
    trained for, with a fresh optimizer state and none of the last rollout's buffers (a
    third of the size; training can resume from it, without Adam's moments).

    The model is read with :func:`load_ppo` (nothing unpickled) for these spaces.
    """
    src, dst = Path(src), Path(dst)
    settings = read_policy_settings(src)
    model = load_ppo(src, observation_space, action_space)
    optimizer = model.policy.optimizer
    model.policy.optimizer = type(optimizer)(model.policy.parameters(), **optimizer.defaults)
    tmp = dst.with_name(dst.name + ".part.zip")
    model.save(tmp)
    if settings is not None:
        write_policy_settings(tmp, settings)
    os.replace(tmp, dst)
    return dst


#: The zip entry with the env settings a policy was trained for.
SETTINGS_ENTRY = "offroad_policy.json"


class PolicySettings(Section):
    """The env a policy was trained for (``offroad_policy.json`` in its ``model.zip``).

    Attributes:
        observation_mode: ``online``, ``ground_truth`` or ``lidar`` (it fixes the
            observation space).
        world: ``WorldConfig`` of the training worlds as JSON (empty: the default world).
        goal_distance: Full start-to-goal distance range, metres.
        max_episode_steps: Episode length, steps (None: the env's default).
        trained_steps: Env steps trained.
        features_extractor: The policy's feature extractor (:mod:`offroad.envs.policies`).
    """

    format: Literal["offroad-policy"] = "offroad-policy"
    version: Literal[1] = 1
    observation_mode: Literal["online", "ground_truth", "lidar"]
    world: dict[str, Any] = Field(default_factory=dict)
    goal_distance: tuple[float, float] | None = None
    max_episode_steps: int | None = Field(None, ge=1)
    trained_steps: int = Field(0, ge=0)
    features_extractor: Literal["nature", "compact"] = "nature"


def write_policy_settings(path: str | Path, settings: PolicySettings) -> None:
    """Add (or replace) :data:`SETTINGS_ENTRY` in a saved model, atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename != SETTINGS_ENTRY:
                dst.writestr(info, src.read(info.filename))
        dst.writestr(SETTINGS_ENTRY, settings.model_dump_json(indent=2))
    os.replace(tmp, path)


def read_policy_settings(path: str | Path) -> PolicySettings | None:
    """The settings a model was trained for, or None for a model without them (trained
    elsewhere); ``ValueError`` naming the file for malformed settings."""
    path = Path(path)
    read_model_data(path)  # the file is a model, within the size limits
    with zipfile.ZipFile(path) as z:
        if SETTINGS_ENTRY not in z.namelist():
            return None
        info = z.getinfo(SETTINGS_ENTRY)
        if info.file_size > _MAX_DATA_BYTES:
            raise ValueError(f"{path}: entry {SETTINGS_ENTRY!r} is over {_MAX_DATA_BYTES} bytes")
        raw = z.read(SETTINGS_ENTRY)
    try:
        data = json.loads(raw)
    except (UnicodeDecodeError, ValueError):
        raise ValueError(f"{path}: entry {SETTINGS_ENTRY!r} is not JSON") from None
    return PolicySettings.from_mapping(data, f"{path}:{SETTINGS_ENTRY}")


#: Observation modes with a policy shipped in ``offroad/assets/policies``
#: (``ppo_<mode>.zip``), the first being ``--driver ppo``'s default.
SHIPPED_MODES = ("ground_truth", "online")


def shipped_policy(mode: str | None = None) -> Path:
    """The path of the policy shipped for ``mode`` (None: the first of
    :data:`SHIPPED_MODES`); ``ValueError`` naming the mode where none ships."""
    from importlib import resources

    mode = mode or SHIPPED_MODES[0]
    if mode not in SHIPPED_MODES:
        raise ValueError(
            f"mode {mode!r}: no policy ships for it (shipped: {', '.join(SHIPPED_MODES)}); "
            "train one with offroad train and pass ppo:PATH"
        )
    path = Path(str(resources.files("offroad.assets") / "policies" / f"ppo_{mode}.zip"))
    if not path.is_file():
        raise ValueError(f"mode {mode!r}: the shipped policy {path} is missing from the install")
    return path
