"""Batched parametric sweeps: many members of one scene as one compiled program (DESIGN.md §2).

Every member is built on the host from the scene function with its own keyword arguments; the
members must then differ in traced leaves of ``Model`` and ``State`` only (densities, moduli,
wall-motion amplitudes, gravity, initial positions of the same particles), so that one ``vmap``
of the step runs them all. A parameter that changes array shapes or static switches (``dx``,
the number of members, plasticity on/off) is refused with a message naming it. Capacities that
the build sizes from each member's start (near-wall rows, links, candidate slots, contact pairs,
neighbour slots) are taken at the largest member's, so that the batch shares one shape.

The batch axis is sharded over the local devices (``jax.sharding``), and under
``jax.distributed`` each process runs its share of the members and the results are gathered, so
a sweep moves from a laptop to a GPU cluster without a line changed.

A member that fails (NaN, a CG or Newton failure) is reported in its own summary without spoiling
the others (the lanes of a ``vmap`` are independent); a member whose lists overflow is re-run
alone by :func:`jaxfsi.run`, which grows them, and its series replace the batched ones.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from typing import Any, Callable, Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .build import build
from .errors import RECOVERABLE, ErrorBit, describe
from .probes import evaluate
from .run import SimulationError, capacity_key, grown_physics, run, with_new_neighbours
from .scene import Scene
from .simulate import simulate_first
from .sph.neighbours import MEMBERS_AXIS, widened

#: Re-allocations of the batch's capacities per chunk (as ``jaxfsi.run``'s default) before the
#: members still overflowing are left to be re-run alone.
MAX_REALLOCATIONS = 5

#: Static capacities the build sizes from a member's initial state; a batch takes the largest.
_CAPACITIES = {"fluid": ("wall_rows", "wall_links", "ppe_slots"), "walls": ("candidate_capacity",),
               "frame": ("contact_pairs",)}


@dataclasses.dataclass
class SweepResult:
    """What :func:`sweep` returns.

    Attributes:
        params: one dict of keyword arguments per member, in member order.
        series: ``"t"`` (frames,) and every probe, ``(members, frames)``.
        summary: per member: ``errors`` (a sentence, "" when none), ``rerun_alone`` (whether the
            member still overflowed after the batch's re-allocations and was re-run by itself),
            its final probe values.
        timing: ``compile_s``, ``run_s`` of the batch (re-allocations' recompiles and re-runs
            included), ``reallocations`` (of the batch's capacities, all chunks), ``members``,
            ``devices``, ``processes``,
            ``dt`` (s, the step every member ran with), ``t_end`` (s), ``steps`` and
            ``steps_per_frame`` (the last frame may have fewer).
    """

    params: list[dict[str, Any]]
    series: dict[str, np.ndarray]
    summary: list[dict[str, Any]]
    timing: dict[str, Any]

    @property
    def failed(self) -> list[int]:
        """Members whose run set an error bit that is not recoverable."""
        return [i for i, s in enumerate(self.summary) if s["errors"]]

    def table(self) -> list[dict[str, Any]]:
        """One row per member: its parameters, final probe values and errors."""
        return [{**p, **s} for p, s in zip(self.params, self.summary)]


def members_of(grid: Mapping[str, Sequence[Any]], *, product: bool = True) -> list[dict[str, Any]]:
    """The members' keyword arguments: the Cartesian product of ``grid``'s value lists, or (with
    ``product=False``) their element-wise zip, which needs lists of one length."""
    if not grid:
        raise ValueError("sweep: the grid is empty; give at least one parameter and its values, "
                         "e.g. {'peak_velocity': [1.0, 2.0, 3.0]}")
    names = list(grid)
    values = []
    for name in names:
        vals = grid[name]
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Sequence | np.ndarray):
            raise ValueError(f"sweep: grid[{name!r}] = {vals!r} is not a list of values")
        if len(vals) == 0:
            raise ValueError(f"sweep: grid[{name!r}] has no values")
        values.append(list(vals))
    if product:
        return [dict(zip(names, combo)) for combo in itertools.product(*values)]
    lengths = {name: len(v) for name, v in zip(names, values)}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"sweep(product=False): the value lists differ in length {lengths}; "
                         "give lists of one length, or product=True for every combination")
    return [dict(zip(names, combo)) for combo in zip(*values)]


def _physics_difference(a, b, path="physics") -> str | None:
    """The first static field where two physics differ, as ``"path: a != b"``, or None."""
    if a is None or b is None or not dataclasses.is_dataclass(a):
        return None if a == b else f"{path}: {a!r} != {b!r}"
    if type(a) is not type(b):
        return f"{path}: {type(a).__name__} != {type(b).__name__}"
    for field in dataclasses.fields(a):
        found = _physics_difference(getattr(a, field.name), getattr(b, field.name),
                                    f"{path}.{field.name}")
        if found:
            return found
    return None


def _with_capacities(physics, like):
    """``physics`` with the build-sized capacities of ``like``."""
    for sub, names in _CAPACITIES.items():
        part, ref = getattr(physics, sub), getattr(like, sub)
        if part is not None and ref is not None:
            physics = dataclasses.replace(
                physics, **{sub: dataclasses.replace(part, **{n: getattr(ref, n) for n in names})})
    return physics


def _common_physics(physics: list):
    """One physics for all members: the largest of each build-sized capacity; every other static
    field must agree (else the member is refused, naming the field)."""
    common = physics[0]
    for sub, names in _CAPACITIES.items():
        part = getattr(common, sub)
        if part is not None:
            largest = {n: max(getattr(getattr(p, sub), n) for p in physics
                              if getattr(p, sub) is not None) for n in names}
            common = dataclasses.replace(common, **{sub: dataclasses.replace(part, **largest)})
    return common


def _same_shapes(trees: list, what: str, members: list[dict]) -> None:
    """Refuse members whose ``what`` (model or state) leaves differ in shape or dtype."""
    ref = jax.tree_util.tree_flatten_with_path(trees[0])[0]
    for i, tree in enumerate(trees[1:], 1):
        leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
        if len(leaves) != len(ref):
            raise ValueError(f"sweep: member {i} {members[i]} has a differently shaped {what} than "
                             f"member 0 {members[0]}: these parameters cannot share one batch")
        for (path, a), (_, b) in zip(ref, leaves):
            if np.shape(a) != np.shape(b) or jnp.result_type(a) != jnp.result_type(b):
                raise ValueError(
                    f"sweep: member {i} {members[i]} changes the shape of {what}"
                    f"{jax.tree_util.keystr(path)} from {np.shape(a)} to {np.shape(b)} (member 0 "
                    f"{members[0]}); a parameter that changes array shapes, like dx or the number "
                    "of members, cannot be batched: sweep it with separate runs")


def _stack(trees: list):
    """Stack members' pytrees along a new leading axis, with the first member's tree structure
    (members' neighbour lists carry equivalent but distinct update functions)."""
    treedef = jax.tree_util.tree_structure(trees[0])
    columns = zip(*(jax.tree_util.tree_leaves(t) for t in trees))
    return jax.tree_util.tree_unflatten(treedef, [jnp.stack(c) for c in columns])


def _build_members(scene_fn, members):
    """Build every member at one time step (the smallest member's: every member stays within its
    own stability limit) and one set of capacities."""
    scenes = [scene_fn(**kw) for kw in members]
    for i, s in enumerate(scenes):
        if not isinstance(s, Scene):
            raise TypeError(f"sweep: the scene function returned {type(s).__name__} for member {i} "
                            f"{members[i]}, not a Scene")
    dt = min(s.dt for s in scenes)
    t_end = scenes[0].t_end
    scenes = [s.replace(dt=dt, t_end=t_end) for s in scenes]
    built = [build(s) for s in scenes]
    physics = _common_physics([b[0] for b in built])
    for i, (p, _, _) in enumerate(built):
        diff = _physics_difference(physics, _with_capacities(p, physics))
        if diff:
            raise ValueError(f"sweep: member {i} {members[i]} changes the static configuration "
                             f"({diff}) from member 0 {members[0]}: such a parameter switches "
                             "code paths or sizes and cannot be batched; sweep it with separate runs")
    states = _same_width([b[2] for b in built])
    models = [b[1] for b in built]
    _same_shapes(models, "model", members)
    _same_shapes(states, "state", members)
    return scenes, physics, models, states


def _same_width(states: list) -> list:
    """Members' states with neighbour lists of one shape: the widest member's rows and its
    largest cells (:func:`jaxfsi.sph.neighbours.widened`)."""
    if states[0].nbrs is None:
        return states
    width = max(s.nbrs.max_occupancy for s in states)
    cells = max(s.nbrs.cell_list_capacity for s in states)
    return [eqx.tree_at(lambda st: st.nbrs, s, widened(s.nbrs, width, cells)) for s in states]


def _batch_chunk(physics, model_b, state_b, n_steps, active, probes, compiled, devices):
    """One chunk of the batch. Where any member overflows a list or capacity (a recoverable
    bit), the capacities are grown for all members from the chunk's start, as :func:`jaxfsi.run`
    grows a single run's, and the chunk is re-run: the batch goes on together instead of
    finishing a run whose overflowed members must all be re-run alone. After
    ``MAX_REALLOCATIONS`` the chunk is kept, and its overflowing members are re-run alone at the
    end. Returns the new states, the probe row, the physics, the run and compile times (s) and
    the re-allocations made."""
    run_s = compile_s = 0.0
    for reallocations in range(MAX_REALLOCATIONS + 1):
        key = capacity_key(physics, state_b)
        if key not in compiled:
            t0 = time.perf_counter()
            compiled[key] = _batched.lower(physics, model_b, state_b, n_steps, active, probes).compile()
            compile_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        new_b, row = jax.block_until_ready(compiled[key](physics, model_b, state_b, n_steps, active,
                                                         probes))
        run_s += time.perf_counter() - t0
        fresh = ErrorBit(int(np.bitwise_or.reduce(np.asarray(new_b.errors) & ~np.asarray(state_b.errors))))
        if not (fresh & RECOVERABLE) or reallocations == MAX_REALLOCATIONS:
            return new_b, row, physics, run_s, compile_s, reallocations
        physics = grown_physics(physics, fresh)
        if fresh & ErrorBit.NEIGHBOUR_OVERFLOW:
            n = state_b.errors.shape[0]
            members = [jax.tree_util.tree_map(lambda a: a[i], state_b) for i in range(n)]
            members = _same_width([with_new_neighbours(physics, m, reallocations + 1) for m in members])
            state_b = _shard(_stack(members), n, devices)


def _shard(tree, n_members: int, devices):
    """Pad the batch to a multiple of the device count (repeating the last member) and place it
    split over ``devices`` along the batch axis."""
    n_dev = len(devices)
    padded = -(-n_members // n_dev) * n_dev
    if padded != n_members:
        tree = jax.tree_util.tree_map(
            lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], padded - n_members, 0)]), tree)
    if n_dev == 1:
        return jax.device_put(tree, devices[0])
    mesh = jax.sharding.Mesh(np.asarray(devices), ("members",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("members"))
    return jax.device_put(tree, sharding)


def _batched_chunk(physics, models, states, n_steps, n_active, probes):
    def one(model, state):
        new = simulate_first(physics, model, state, n_steps, n_active)
        return new, evaluate(probes, physics, model, new)

    return jax.vmap(one, axis_name=MEMBERS_AXIS)(models, states)


_batched = eqx.filter_jit(_batched_chunk)


def sweep(scene_fn: Callable[..., Scene], grid: Mapping[str, Sequence[Any]], *,
          t_end: float | None = None, save_dt: float | None = None, product: bool = True,
          devices: Sequence[Any] | None = None, progress: bool = True) -> SweepResult:
    """Run every member of a parametric sweep of ``scene_fn`` as one batched, compiled program.

    Args:
        scene_fn: a scene function, e.g. ``jaxfsi.scenes.piston_bore``; each member is
            ``scene_fn(**member)``. To sweep a scene you built yourself, wrap it in a function of
            the swept values.
        grid: parameter name → values, e.g. ``{"peak_velocity": [1, 2, 3], "rho": [450, 500]}``.
        t_end: end time (s); default the first member's ``t_end``.
        save_dt: interval between recorded frames (s); default t_end / 50.
        product: every combination of the grid's values (True) or their element-wise zip.
        devices: the devices to split the batch over; default this process's local devices.
        progress: show a progress bar.

    Under ``jax.distributed`` (``jax.process_count() > 1``) each process runs the members
    ``process_index::process_count`` on its own devices and every process returns all members.

    Returns:
        A :class:`SweepResult` with every member's probe series and summary.

    Raises:
        ValueError: an empty or ragged grid, or a parameter that changes shapes or static switches.
    """
    members = members_of(grid, product=product)
    scenes, physics, models, states = _build_members(scene_fn, members)
    n_proc, rank = jax.process_count(), jax.process_index()
    mine = list(range(rank, len(members), n_proc))
    devices = list(jax.local_devices() if devices is None else devices)
    dt = scenes[0].dt
    t_end = scenes[0].t_end if t_end is None else t_end
    save_dt = t_end / 50 if save_dt is None else save_dt
    if not (t_end > 0 and save_dt > 0):
        raise ValueError(f"sweep: t_end = {t_end!r} and save_dt = {save_dt!r} must be positive (s)")
    n_total = max(1, math.ceil(t_end / dt - 1e-9))
    per_chunk = min(n_total, max(1, int(round(save_dt / dt))))
    n_chunks = math.ceil(n_total / per_chunk)
    probes = scenes[0].probes

    model_b = _shard(_stack([models[i] for i in mine]), len(mine), devices)
    state_b = _shard(_stack([states[i] for i in mine]), len(mine), devices)
    first = jax.vmap(lambda m, s: evaluate(probes, physics, m, s))(model_b, state_b)
    rows, compiled, run_s, compile_s, reallocations = [first], {}, 0.0, 0.0, 0
    for chunk in tqdm(range(n_chunks), desc=f"sweep of {len(members)}", disable=not progress,
                      unit="frame"):
        active = jnp.int32(min(per_chunk, n_total - chunk * per_chunk))
        state_b, row, physics, chunk_run_s, chunk_compile_s, grown = _batch_chunk(
            physics, model_b, state_b, per_chunk, active, probes, compiled, devices)
        run_s += chunk_run_s
        compile_s += chunk_compile_s
        reallocations += grown
        rows.append(row)
    local = {k: np.stack([np.asarray(r[k])[:len(mine)] for r in rows], 1) for k in rows[0]}
    local["errors"] = np.asarray(state_b.errors)[:len(mine)]
    gathered = _gather(local, mine, len(members), n_proc)

    series = {k: v for k, v in gathered.items() if k not in ("t", "errors")}
    summary = []
    for i, member in enumerate(members):
        bits = ErrorBit(int(gathered["errors"][i]))
        info = {"rerun_alone": bool(bits & RECOVERABLE)}
        failure = describe(int(bits & ~RECOVERABLE)) if bits & ~RECOVERABLE else ""
        if info["rerun_alone"]:
            try:
                alone = run(scenes[i], t_end=t_end, save_dt=save_dt, progress=False)
            except SimulationError as err:  # it failed alone too: keep the batch's series
                failure = str(err)
            else:
                for k in series:
                    series[k][i] = alone.series[k][:series[k].shape[1]]
                failure = ""
        info["errors"] = failure
        info.update({f"final_{k}": float(v[i, -1]) for k, v in series.items()})
        summary.append(info)
    series = {"t": gathered["t"][0], **series}
    timing = {"compile_s": compile_s, "run_s": run_s, "reallocations": reallocations, "members": len(members),
              "devices": len(devices), "processes": n_proc, "dt": dt, "t_end": t_end,
              "steps": n_total, "steps_per_frame": per_chunk}
    return SweepResult(params=members, series=series, summary=summary, timing=timing)


def _gather(local: dict, mine: list[int], n_members: int, n_proc: int) -> dict:
    """Every member's arrays in member order, from this process's share (and, under
    ``jax.distributed``, every other process's, by an all-gather)."""
    if n_proc == 1:
        return local
    from jax.experimental import multihost_utils

    share = -(-n_members // n_proc)
    padded = {k: np.concatenate([v, np.repeat(v[-1:], share - len(v), 0)]) if len(v) < share else v
              for k, v in local.items()}
    every = multihost_utils.process_allgather(padded)  # (processes, share, ...)
    out = {}
    for k, v in every.items():
        full = np.empty((n_members,) + v.shape[2:], v.dtype)
        for rank in range(n_proc):
            ids = list(range(rank, n_members, n_proc))
            full[ids] = v[rank, :len(ids)]
        out[k] = full
    return out
