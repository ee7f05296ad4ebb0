"""The evaluation runner: (motion, target identity, method) items -> one tidy row each.

Methods (seed §4.2): ``simple`` copies the source rotations and translation onto the target
body; ``simple-g`` then grounds the sequence on the target body (lowest vertex on the floor);
``humos`` / ``humos:CKPT`` retargets with a trained c-VAE; ``source`` is the reference row: the
source motion unchanged on its own source body (the target identity is ignored), i.e. what the
metrics say of the captured motion itself. Every item gets the five
kinematic metrics, the cross-check statistics and, when ``simulate`` is on, the simulation
metrics (assisted and unassisted PD tracking).

Resumable: every finished item is appended as one JSON line (flushed and fsynced) to
``items[.shardK].jsonl`` under the output folder; a re-run skips the items found there, so
an interrupted run loses at most the item in flight. Tables and the summary are rewritten
(atomically) from all item files at the end.
"""

from __future__ import annotations

import dataclasses
import json
import os
import traceback
from pathlib import Path

from humos_sim.constants import LEARNING_FPS
from humos_sim.errors import InputError

BASELINES = ("simple", "simple-g", "source", "simple-p", "source-p")
SOURCE_METHODS = ("source", "source-p")  # evaluated on the source body, whatever the target


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    motions: tuple[str, ...]
    """Motion specs (``deepmimic:walk``, ``file.npz``)."""
    identities: tuple[str, ...]
    """Target identity specs (presets, key=value, JSON files)."""
    methods: tuple[str, ...] = ("simple", "simple-g")
    """``simple``, ``simple-g``, ``source``, ``simple-p``, ``source-p``, ``humos`` (shipped checkpoint)
    or ``humos:PATH``."""
    source_identity: str = "adult-male"
    """Identity of motions that carry none (DeepMimic clips carry their fitted body)."""
    max_seconds: float | None = None
    """Truncate each source motion to this duration (s); None keeps it whole."""
    simulate: bool = True
    """Run PD tracking (assisted and unassisted) for the simulation metrics."""
    assist_vertical_timeconst: float | None = None
    """Assisted tracking: time constant (s) of the assist's vertical axis
    (``tracking.TrackConfig.assist_vertical_timeconst``); None keeps the stiff default."""
    shard: tuple[int, int] = (0, 1)
    """(index, count): this process evaluates the items with position % count == index."""

    def validate(self) -> "EvalConfig":
        if not self.motions:
            raise InputError("--motions: expected at least one motion spec")
        if not self.identities:
            raise InputError("--identities: expected at least one identity spec")
        for m in self.methods:
            if m not in BASELINES and m != "humos" and not m.startswith("humos:"):
                raise InputError(f"--methods: unknown method {m!r}; expected simple, simple-g, source, "
                                 "simple-p, source-p, humos or humos:CKPT")
        k, n = self.shard
        if not (n >= 1 and 0 <= k < n):
            raise InputError(f"--shard: expected K/N with 0 <= K < N, got {k}/{n}")
        if self.max_seconds is not None and not self.max_seconds > 0:
            raise InputError(f"--max-seconds: expected a positive number, got {self.max_seconds}")
        if self.assist_vertical_timeconst is not None and not self.assist_vertical_timeconst > 0:
            raise InputError("--assist-vertical-timeconst: expected a time constant > 0 s, got "
                             f"{self.assist_vertical_timeconst}")
        return self


def item_key(motion: str, identity: str, method: str, digest: str = "") -> str:
    return f"{motion}|{identity}|{method}" + (f"|{digest}" if digest else "")


def _method_fingerprint(method: str) -> str:
    """A humos method's checkpoint file (path, size, mtime): a retrained model re-evaluates."""
    if method in BASELINES:
        return method
    from humos_sim.model.inference import default_model_file  # noqa: PLC0415

    path = Path(method.split(":", 1)[1]) if ":" in method else default_model_file()
    stat = path.stat() if path.is_file() else None
    return f"{method}|{path.resolve()}|{stat.st_size if stat else 0}|{stat.st_mtime_ns if stat else 0}"


def config_digest(config: EvalConfig, method: str) -> str:
    """Hash of what an item's result depends on besides (motion, identity): a re-run with other
    settings or another checkpoint does not reuse old rows."""
    import hashlib  # noqa: PLC0415

    settings = [config.source_identity, config.max_seconds, config.simulate, _method_fingerprint(method)]
    if config.assist_vertical_timeconst is not None:  # unset: the digests of runs made before it
        settings.append(config.assist_vertical_timeconst)
    payload = json.dumps(settings)
    return hashlib.sha256(payload.encode()).hexdigest()[:12]


def read_items(out: Path) -> dict[str, dict]:
    """Finished items of all shards (a torn last line from a killed run is ignored)."""
    rows = {}
    for path in sorted(out.glob("items*.jsonl")):
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows[row["key"]] = row
    return rows


def _append_row(path: Path, row: dict) -> None:
    with open(path, "ab+") as f:
        torn = False
        if f.seek(0, os.SEEK_END) > 0:  # a kill mid-write leaves a line without its newline
            f.seek(-1, os.SEEK_END)
            torn = f.read(1) != b"\n"
        f.write((("\n" if torn else "") + json.dumps(row) + "\n").encode())
        f.flush()
        os.fsync(f.fileno())


class _Retargeter:
    """Applies a method to a source motion for a target body (models loaded once)."""

    def __init__(self):
        self._models = {}

    def load(self, method: str):
        """The (model, config, step) of a humos method (loaded once); None for the baselines."""
        if method in BASELINES:
            return None
        from humos_sim.model.inference import load_model  # noqa: PLC0415

        path = method.split(":", 1)[1] if ":" in method else None
        if path not in self._models:
            self._models[path] = load_model(path)
        return self._models[path]

    def __call__(self, method: str, motion, source, target_body):
        from humos_sim.data.preprocess import ground  # noqa: PLC0415

        if method in ("simple", "source"):
            return motion
        if method == "simple-g":
            return ground(motion, target_body)
        if method in ("simple-p", "source-p"):
            from humos_sim.data.contact import plant_feet  # noqa: PLC0415

            return plant_feet(motion, target_body)
        from humos_sim.model.inference import retarget  # noqa: PLC0415

        model, config, _ = self.load(method)
        return retarget(model, config, motion, target_body.identity, source)


def kinematic_metrics(body, motion) -> dict[str, float]:
    from eval.metrics import motion_metrics  # noqa: PLC0415

    return motion_metrics(motion, body, mass_model="segments").summary()


def crosscheck_stats(body, motion, sim=None) -> dict[str, float | None]:
    from eval.crosscheck import crosscheck  # noqa: PLC0415

    stats = crosscheck(body, motion, sim=sim).statistics()
    return {f"cc_{k}_median": v["median"] for k, v in stats.items()} | {
        f"cc_{k}_p90": v["p90"] for k, v in stats.items()}


SIM_KEYS = ("success", "time_to_fall_s", "mpjpe_mm", "mpjpe_root_relative_mm", "residual_force_mean_n",
            "residual_force_pct_bw", "residual_torque_mean_nm", "floor_support_pct_bw", "torque_rms_nm")


def simulation_metrics(body, motion, assist_vertical_timeconst: float | None = None) -> tuple[dict, object]:
    """Tracking metrics unassisted and assisted (``sim_unassisted_*``, ``sim_assisted_*``; the
    assist's vertical time constant as ``EvalConfig``'s), and the unassisted ``TrackResult``
    (for the cross-check's C and E)."""
    from eval.crosscheck import simulate  # noqa: PLC0415

    row = {}
    unassisted = None
    for assist in (False, True):
        result = simulate(body, motion, assist=assist,
                          assist_vertical_timeconst=assist_vertical_timeconst if assist else None)
        if not assist:
            unassisted = result
        metrics = result.metrics.to_dict()
        prefix = "sim_assisted_" if assist else "sim_unassisted_"
        row.update({prefix + k: metrics[k] for k in SIM_KEYS})
        row[prefix + "failure_reason"] = metrics["failure_reason"]
    row["sim_assisted_vertical_timeconst_s"] = assist_vertical_timeconst
    return row, unassisted


def evaluate_item(body, motion, config: EvalConfig) -> dict:
    row = dict(kinematic_metrics(body, motion))
    sim = None
    if config.simulate:
        sim_row, sim = simulation_metrics(body, motion, config.assist_vertical_timeconst)
        row.update(sim_row)
    row.update(crosscheck_stats(body, motion, sim))
    return row


def plan_items(config: EvalConfig, all_shards: bool = False) -> list[tuple[str, str, str]]:
    items = [(m, i, meth) for m in config.motions for i in config.identities for meth in config.methods]
    k, n = (0, 1) if all_shards else config.shard
    return [it for pos, it in enumerate(items) if pos % n == k]


def run_evaluation(config: EvalConfig, out: str | Path, progress: bool = True) -> list[dict]:
    """Evaluate all (pending) items of this shard, then rewrite the tables; returns all rows."""
    from tqdm import tqdm  # noqa: PLC0415

    from humos_sim.body import Identity, load_body  # noqa: PLC0415
    from humos_sim.data import load_motion  # noqa: PLC0415
    from humos_sim.data.preprocess import resample  # noqa: PLC0415

    config.validate()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    done = read_items(out)
    k, n = config.shard
    items_file = out / ("items.jsonl" if n == 1 else f"items.shard{k}.jsonl")
    digests = {m: config_digest(config, m) for m in config.methods}
    pending = [it for it in plan_items(config) if item_key(*it, digests[it[2]]) not in done]
    source = Identity.parse(config.source_identity)
    retargeter = _Retargeter()
    for method in config.methods:  # a missing or broken checkpoint stops the run before any item
        retargeter.load(method)
    motions, source_rows = {}, {}
    for motion_spec, identity_spec, method in tqdm(pending, desc="evaluate", disable=not progress):
        row = {"key": item_key(motion_spec, identity_spec, method, digests[method]), "motion": motion_spec,
               "identity": identity_spec, "method": method}
        try:
            if motion_spec not in motions:
                m = resample(load_motion(motion_spec), LEARNING_FPS)
                if config.max_seconds is not None:
                    m = m.replace(root_translation=m.root_translation[: int(config.max_seconds * m.fps) + 1],
                                  rotations=m.rotations[: int(config.max_seconds * m.fps) + 1])
                motions[motion_spec] = m
            identity = Identity.parse(identity_spec)
            row["identity"] = identity.label
            motion = motions[motion_spec]
            if method in SOURCE_METHODS:  # one evaluation per motion, whatever the target
                if (motion_spec, method) not in source_rows:
                    body = load_body(motion.source_identity or source)
                    source_rows[motion_spec, method] = evaluate_item(
                        body, retargeter(method, motion, motion.source_identity or source, body), config)
                row.update(source_rows[motion_spec, method])
            else:
                body = load_body(identity)
                retargeted = retargeter(method, motion, motion.source_identity or source, body)
                row.update(evaluate_item(body, retargeted, config))
            row["status"], row["failure_reason"] = "ok", ""
        except (InputError, ValueError, RuntimeError, FloatingPointError) as exc:  # this item only
            row["status"] = "failed"
            row["failure_reason"] = f"{type(exc).__name__}: {exc}"
            row["traceback"] = traceback.format_exc(limit=3)
        _append_row(items_file, row)
    planned = {item_key(*it, digests[it[2]]) for it in plan_items(config, all_shards=True)}
    rows = [row for key, row in read_items(out).items() if key in planned]
    from eval.tables import write_tables  # noqa: PLC0415

    write_tables(rows, out, order=config.methods)
    return rows
