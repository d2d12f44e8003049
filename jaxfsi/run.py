"""The host driver around :func:`jaxfsi.simulate` (DESIGN.md §5, §6): chunked scan, probes,
neighbour-overflow re-allocation and re-run, HDF5/XDMF output, summary and a progress bar."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import signal
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .build import allocate_neighbours, build
from .errors import RECOVERABLE, ErrorBit, describe
from .frame.events import error_advice, run_summary
from .inputs import check_run
from .io import checkpoint
from .io.hdf5 import Writer, run_attributes
from .probes import evaluate
from .scene import Scene
from .simulate import simulate_first


class SimulationError(RuntimeError):
    """A run stopped on an unrecoverable error bit (NaN, CG failure, escape, …)."""


@dataclasses.dataclass
class Result:
    """What :func:`run` returns.

    Attributes:
        state: the final State.
        series: "t" and every probe of the scene, one value per saved frame.
        summary: JSON-serialisable scalars: timings, steps, CG iterations, errors, metrics.
        out: the output directory, or None.
    """

    state: Any
    series: dict[str, np.ndarray]
    summary: dict[str, Any]
    out: Path | None = None


_chunk = eqx.filter_jit(simulate_first)
_probe = eqx.filter_jit(evaluate)


def with_new_neighbours(physics, state, growth: int):
    """The same state with a re-allocated neighbour list that has ``growth`` more slots."""
    nbrs = allocate_neighbours(physics, state.fluid, state.walls,
                               extra_capacity=state.nbrs.idx.shape[1] // 4 * growth)
    return eqx.tree_at(lambda s: s.nbrs, state, nbrs)


def _with_more_candidates(physics):
    """The same physics with half as many again candidate-feature slots per particle, at least 4
    more (a static shape). Growing by a fraction, not a fixed count, lets a scene whose particles
    see many more features than the build guessed (a thin member cut into many short elements,
    seen whole by a coarse particle's support) reach its need within the re-allocations allowed."""
    now = physics.walls.candidate_capacity
    walls = dataclasses.replace(physics.walls, candidate_capacity=now + max(now // 2, 4))
    return eqx.tree_at(lambda p: p.walls, physics, walls)


def _with_more_fluid_room(physics, capacity: str):
    """The same physics with half as much again of the static fluid ``capacity`` (``wall_rows``,
    ``wall_links`` or ``ppe_slots``), at most what it can use (a row or a slot per particle, a
    link per candidate slot)."""
    fluid = physics.fluid
    now = getattr(fluid, capacity)
    most = fluid.n_particles
    if capacity == "wall_links":
        most *= physics.walls.candidate_capacity
    grown = min(most, now + max(now // 2, 1))
    return eqx.tree_at(lambda p: p.fluid, physics, dataclasses.replace(fluid, **{capacity: grown}))


def _with_more_contact_pairs(physics):
    """The same physics with half as many again candidate element pairs for contact (a multiple
    of 8, the broad phase's chunk)."""
    frame = physics.frame
    grown = -(-(frame.contact_pairs + max(frame.contact_pairs // 2, 8)) // 8) * 8
    return eqx.tree_at(lambda p: p.frame, physics, dataclasses.replace(frame, contact_pairs=grown))


def _run_chunk(physics, model, state, n_steps, compiled, max_reallocations, n_active=None,
               notify=None):
    """One chunk; on a recoverable overflow re-allocate from the chunk's start and re-run.
    Returns the new state, the run time, the re-allocations and the physics (more candidate slots
    near-wall rows or PPE slots after their overflow). ``notify(message)`` is told of each
    re-allocation before the recompile it causes (which can take minutes for a large coupled
    scene, so a progress bar that stops moving says why)."""
    reallocations = 0
    while True:
        key = capacity_key(physics, state)
        if key not in compiled:
            t0 = time.perf_counter()
            compiled[key] = _chunk.lower(physics, model, state, n_steps,
                                         jnp.int32(n_steps)).compile()
            compiled.setdefault("compile_s", 0.0)
            compiled["compile_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        active = n_steps if n_active is None else n_active
        new = jax.block_until_ready(compiled[key](physics, model, state, n_steps,
                                                  jnp.int32(active)))
        elapsed = time.perf_counter() - t0
        fresh = ErrorBit(int(new.errors) & ~int(state.errors))
        if not (fresh & RECOVERABLE):
            return new, elapsed, reallocations, physics
        if reallocations >= max_reallocations:
            raise SimulationError(
                f"neighbour or contact lists still overflow after {reallocations} re-allocations at "
                f"step {int(state.step)}: {describe(fresh)}"
            )
        reallocations += 1
        if notify is not None:
            notify(f"step {int(state.step)}: {describe(fresh)}; growing the lists and recompiling "
                   f"(re-allocation {reallocations} of at most {max_reallocations})")
        physics = grown_physics(physics, fresh)
        if fresh & ErrorBit.NEIGHBOUR_OVERFLOW:
            state = with_new_neighbours(physics, state, reallocations)


def capacity_key(physics, state):
    """The static sizes a compiled chunk is specialised to: the neighbour list's shape, the
    candidate slots, the fluid's near-wall rows, links and PPE slots, the contact pairs."""
    return (state.nbrs.idx.shape if state.nbrs is not None else None,
            None if physics.walls is None else physics.walls.candidate_capacity,
            None if physics.fluid is None else (physics.fluid.wall_rows, physics.fluid.wall_links,
                                                physics.fluid.ppe_slots),
            None if physics.frame is None else physics.frame.contact_pairs)


def grown_physics(physics, fresh: ErrorBit):
    """``physics`` with more room in each static capacity whose overflow bit is in ``fresh``
    (the neighbour list, part of the state, is re-allocated by the caller)."""
    if fresh & ErrorBit.CANDIDATE_OVERFLOW:
        physics = _with_more_candidates(physics)
    if fresh & ErrorBit.WALL_ROWS_OVERFLOW:
        physics = _with_more_fluid_room(physics, "wall_rows")
    if fresh & ErrorBit.WALL_LINKS_OVERFLOW:
        physics = _with_more_fluid_room(physics, "wall_links")
    if fresh & ErrorBit.PPE_SLOTS_OVERFLOW:
        physics = _with_more_fluid_room(physics, "ppe_slots")
    if fresh & ErrorBit.CONTACT_OVERFLOW:
        physics = _with_more_contact_pairs(physics)
    return physics


def _summary(scene, state, series, timings, n_steps, reallocations, compile_s):
    out = {
        "scene": scene.name,
        "dim": scene.dim,
        "dtype": scene.dtype,
        "dt": scene.dt,
        "steps": int(state.step),
        "t_end": float(state.t),
        "compile_s": compile_s,
        "run_s": float(sum(timings)),
        "median_chunk_s": float(statistics.median(timings)) if timings else 0.0,
        "s_per_step": float(sum(timings) / max(n_steps, 1)),
        "neighbour_reallocations": reallocations,
        "errors": describe(int(state.errors)),
        "backend": jax.default_backend(),
    }
    if state.fluid is not None:
        n = int(np.sum(np.asarray(state.fluid.mask)))
        out["particles"] = n
        out["particle_steps_per_s"] = n * n_steps / max(sum(timings), 1e-12)
        if "cg_iterations" in series and len(series["cg_iterations"]) > 1:
            # The frame at t = 0 has had no solve; later frames hold each chunk's last solve.
            solved = series["cg_iterations"][1:]
            out["cg_iterations_mean"] = float(np.mean(solved))
            out["cg_iterations_max"] = float(np.max(solved))
    for key, values in series.items():
        if key != "t" and len(values):
            out[f"final_{key}"] = float(values[-1])
    return out


class _StopBetweenChunks:
    """Ctrl-C (SIGINT) during a run sets ``requested`` instead of raising, so that the driver
    stops after the chunk that is running, with its state checkpointed (main thread only)."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, *_):
        self.requested = True

    def __exit__(self, *_):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def run(scene: Scene, *, t_end: float | None = None, save_dt: float | None = None,
        out: str | Path | None = None, progress: bool = True, max_reallocations: int = 5,
        restart: str | Path | None = None, checkpoint_every: int = 10) -> Result:
    """Build and run ``scene`` to ``t_end`` (s), recording probes every ``save_dt`` (s).

    Args:
        scene: what to simulate (e.g. ``jaxfsi.scenes.dam_break()``).
        t_end: end time; default ``scene.t_end``.
        save_dt: interval between saved frames, at least dt; default t_end / 50 (or dt). Rounded to whole steps; the
            last frame is shorter where needed, so that the run ends on the first step at or past
            t_end (less than one step past it).
        out: directory for ``output.h5``, ``output.xdmf``, ``summary.json``, ``scene.toml`` and
            ``checkpoints/``; None writes nothing.
        progress: show a progress bar.
        max_reallocations: neighbour re-allocations allowed per chunk before giving up.
        restart: the directory of an earlier run of the same scene: continue from its last
            checkpoint (``out`` defaults to it), with its frame interval; the result equals that of
            an uninterrupted run bit for bit (on the CPU). ``t_end`` may extend the run.
        checkpoint_every: write a checkpoint of the complete State every this many frames, and at
            the end (``jaxfsi.io.checkpoint``); 0 only at the end. Needs ``out``.

    Ctrl-C stops the run after the chunk that is running, checkpoints it, writes the output so far
    and raises ``KeyboardInterrupt`` after a line saying how to resume.

    Raises:
        ValueError: on bad input (naming the field), before anything is built or written.
        SimulationError: on NaN/Inf, CG non-convergence, particle escape or Newton failure, naming
            the step and the stage. What was written before stays readable.
    """
    out = restart if out is None else out
    check_run(scene, t_end, save_dt, out)
    checkpoint_every = int(checkpoint_every)
    physics, model, state = build(scene)
    t_end = scene.t_end if t_end is None else t_end
    save_dt = max(t_end / 50, scene.dt) if save_dt is None else save_dt
    n_total = max(1, math.ceil(t_end / scene.dt - 1e-9))
    steps_per_chunk = min(n_total, max(1, int(round(save_dt / scene.dt))))
    rows = [dict((k, float(v)) for k, v in _probe(scene.probes, physics, model, state).items())]
    timings, reallocations, first_chunk = [], 0, 0
    if restart is not None:
        physics, state, record = checkpoint.restore(checkpoint.latest(restart), physics, state)
        steps_per_chunk, first_chunk = record["steps_per_chunk"], record["chunks"]
        rows, timings, reallocations = record["rows"], record["timings"], record["reallocations"]
    n_chunks = math.ceil(n_total / steps_per_chunk)

    writer = None
    if out is not None:
        writer = Writer(out, run_attributes(scene), keep=len(rows) if restart is not None else 0)
        if restart is None:
            shutil.rmtree(writer.directory / checkpoint.FOLDER, ignore_errors=True)
        scene.to_toml(writer.directory / "scene.toml")

    def save_checkpoint(chunks):
        record = dict(steps_per_chunk=steps_per_chunk, chunks=chunks, rows=rows, timings=timings,
                      reallocations=reallocations)
        return checkpoint.save(writer.directory, physics, state, record)

    compiled = {}
    failure = interrupted = None
    try:
        if writer and restart is None:
            writer.write(state, rows[0])
        bar = tqdm(total=n_chunks, initial=first_chunk, desc=scene.name, disable=not progress, unit="frame")
        with _StopBetweenChunks() as stop:
            for chunk in range(first_chunk, n_chunks):
                active = min(steps_per_chunk, n_total - chunk * steps_per_chunk)
                state, elapsed, realloc, physics = _run_chunk(physics, model, state, steps_per_chunk,
                                                              compiled, max_reallocations, active,
                                                              bar.write if progress else None)
                timings.append(elapsed)
                reallocations += realloc
                row = dict((k, float(v)) for k, v in _probe(scene.probes, physics, model, state).items())
                rows.append(row)
                if writer:
                    writer.write(state, row)
                    done = chunk + 1
                    if stop.requested or done == n_chunks or (checkpoint_every and done % checkpoint_every == 0):
                        save_checkpoint(done)
                bar.update(1)
                bar.set_postfix(t=f"{row['t']:.3g}s", cg=row.get("cg_iterations", "-"))
                fatal = ErrorBit(int(state.errors)) & ~RECOVERABLE
                if fatal:
                    failure = SimulationError(
                        f"{scene.name}: stopped after step {int(state.step)} (t = {row['t']:.4g} s): "
                        f"{describe(int(fatal))}{error_advice(physics, model, state, fatal)}"
                    )
                    break
                if stop.requested and chunk + 1 < n_chunks:
                    interrupted = f"interrupted at t = {row['t']:.4g} s (step {int(state.step)})"
                    break
        bar.close()
    finally:
        if writer:
            writer.close()
    if interrupted is not None:
        resume = (f"; resume with: jaxfsi run --restart {writer.directory}" if writer
                  else "; give out= (and restart= to resume) to keep the state")
        print(interrupted + resume, file=sys.stderr)
        raise KeyboardInterrupt(interrupted)
    series = {k: np.asarray([r[k] for r in rows]) for k in rows[0]}
    summary = _summary(scene, state, series, timings, int(state.step), reallocations,
                       compiled.get("compile_s", 0.0))
    summary.update(run_summary(physics, model, state))  # the frame's fracture events
    out_dir = None
    if writer:
        out_dir = writer.directory
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if failure is not None:
        raise failure
    return Result(state=state, series=series, summary=summary, out=out_dir)
