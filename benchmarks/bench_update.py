"""``HECKohonen.update`` grows where the points are new and keeps the rest (issue 15, item 3).

1. *The shifted room*: the bundled room's map, updated with half of the same room shifted 1 km
   east; the other half is held out. Nodes before/after and in the new room, the held-out
   log-likelihood of the new room under the new room's nodes and under a fresh fit on the same
   half (target: within 0.1 nats/point), the same under the whole updated map (its mixture
   weights give the new room a third of the mass, so ln 1/3 = -1.1 lower), the largest
   displacement of an old node (target < 1 cm) and of its covariance, and the time per update.
2. *Small updates*: one point, five points, four scattered far points, and a second run of the
   whole room: what happened to the points (near, far, seeded, ignored), node counts (target:
   one point changes none), divisions, the largest old-node displacement, the time.
3. *Repeated small updates* (a tracker's pattern): 30 updates of 3 of the map's own points on
   the room and the floor maps: levels and the detail level's calibration kept, time each.
4. *The changed floor* (:func:`hecmap.simulate.changed_world`: a 0.6 m box added in room D,
   room A's table removed): the floor's map updated with the whole new run, or with its
   novelty at p = 0.9 only (``far=0.9``, what a tracker feeds), then the nodes on the removed
   table taken away with ``gone=`` (chosen here by the table's known outline; the tracker
   decides it from beams seeing through them). Share of the box's points explained at p = 0.9,
   node counts, the largest displacement of the old nodes, time.

Times are one update each (median of ``repeats`` copies), levels of detail included, measured on
a shared 2-core machine: upper bounds.

Run: ``python -m benchmarks.bench_update [--quick]``.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from benchmarks._common import Table, main_for

FloatArray = npt.NDArray[np.float64]
SHIFT = np.array([1000.0, 0.0])


def _timed_update(model: Any, X: FloatArray, repeats: int, **kw: Any) -> tuple[Any, float]:
    """The updated copy of ``model`` and the median seconds of ``repeats`` updates."""
    copies = [copy.deepcopy(model) for _ in range(repeats)]
    times = []
    for c in copies:
        t0 = time.perf_counter()
        c.update(X, **kw)
        times.append(time.perf_counter() - t0)
    return copies[0], float(np.median(times))


def _moved(before: Any, after: Any) -> tuple[float, float, float]:
    """Largest and median mean displacement (m) and largest relative covariance change of the
    old nodes (by index: old nodes keep their slots unless they divide)."""
    k = before.means_.shape[0]
    dm = np.linalg.norm(after.means_[:k] - before.means_, axis=1)
    dc = np.linalg.norm(after.covariances_[:k] - before.covariances_, axis=(1, 2))
    rel = dc / np.linalg.norm(before.covariances_, axis=(1, 2))
    return float(dm.max()), float(np.median(dm)), float(rel.max())


def _shifted(seeds: list[int], repeats: int) -> Table:
    from hecmap.io import load_log
    from hecmap.model import HECKohonen

    X = load_log("room").points()
    table = Table(
        title="update: the room's map updated with the same room 1 km away (half; half held out)",
        columns=[
            "seed",
            "nodes before",
            "after",
            "in new room",
            "fresh fit nodes",
            "LL fresh",
            "LL new-room nodes",
            "difference",
            "LL whole map",
            "max old-node move (m)",
            "max old cov change (rel)",
            "update s",
        ],
    )
    for seed in seeds:
        m = HECKohonen(random_state=seed).fit(X)
        order = np.random.default_rng(seed).permutation(X.shape[0])
        learn, held = X[order[::2]] + SHIFT, X[order[1::2]] + SHIFT
        u, seconds = _timed_update(m, learn, repeats)
        new = np.flatnonzero(u.means_[:, 0] > 500.0)
        fresh = HECKohonen(random_state=seed).fit(learn)
        ll_fresh = fresh.score(held)
        ll_new = float(np.mean(u.nodes_.subset(new).log_density(held)))
        dm, _, dc = _moved(m, u)
        table.add(
            seed,
            m.nodes_.n_nodes,
            u.nodes_.n_nodes,
            new.size,
            fresh.nodes_.n_nodes,
            round(ll_fresh, 3),
            round(ll_new, 3),
            round(ll_new - ll_fresh, 3),
            round(u.score(held), 3),
            dm,
            dc,
            round(seconds, 3),
        )
    table.notes.append(
        "Targets: new-room LL within 0.1 nats/point of the fresh fit; old nodes move < 1 cm. "
        "Before issue 15 the update kept 26 nodes, one stretched (sigma 2.58 m) over the new room."
    )
    return table


def _small(repeats: int) -> Table:
    from hecmap.io import load_log
    from hecmap.io.floorplan import load_plan
    from hecmap.model import HECKohonen
    from hecmap.simulate import simulate_log

    X = load_log("room").points()
    m = HECKohonen(random_state=0).fit(X)
    second = simulate_log(load_plan("room"), seed=1).points()
    cases = [
        ("1 room point", X[:1]),
        ("5 room points", X[100:105]),
        ("4 scattered far points", np.array([[50.0, 0], [-40, 30], [20, -60], [0, 90]])),
        ("a second run of the room", second),
    ]
    table = Table(
        title="update: small updates and a second run (room map)",
        columns=[
            "new points",
            "N",
            "near",
            "far",
            "seeded",
            "ignored",
            "nodes before",
            "after",
            "seeded nodes",
            "divided",
            "max old-node move (m)",
            "median (m)",
            "update s",
        ],
    )
    for name, pts in cases:
        u, seconds = _timed_update(m, pts, repeats)
        st = u.last_update_
        dm, med, _ = _moved(m, u)
        table.add(
            name,
            st.points,
            st.near,
            st.far,
            st.seeded,
            st.ignored,
            st.nodes_before,
            st.nodes_after,
            st.seeded_nodes,
            st.divided,
            dm,
            med,
            round(seconds, 3),
        )
    table.notes.append(
        "Target: one point changes no node count (before issue 15: 26 -> 25). A node that divides "
        "keeps one daughter in its slot, so 'max old-node move' of a run with divisions is the "
        "daughter's offset, not a drag."
    )
    return table


def _repeated(n_updates: int) -> Table:
    """A tracker's pattern: many updates of a few points each, on the room and the floor."""
    from hecmap.io import load_log
    from hecmap.model import HECKohonen

    table = Table(
        title=f"update: {n_updates} updates of 3 points each (a tracker's pattern)",
        columns=[
            "map",
            "nodes per level before",
            "after",
            "detail level 0.9 radius before",
            "after",
            "largest node move (m)",
            "median s per update",
        ],
    )
    for name in ("room", "floor"):
        X = load_log(name).points()
        m = HECKohonen(random_state=0).fit(X)
        before = [lv.n_nodes for lv in m.levels_]
        r0 = float(m.levels_[-1].radius(0.9))
        u = copy.deepcopy(m)
        pick = np.random.default_rng(0).permutation(X.shape[0])[: 3 * n_updates]
        times = []
        for i in range(n_updates):
            t0 = time.perf_counter()
            u.update(X[pick[3 * i : 3 * i + 3]])
            times.append(time.perf_counter() - t0)
        dm, _, _ = _moved(m, u)
        table.add(
            name,
            "/".join(map(str, before)),
            "/".join(str(lv.n_nodes) for lv in u.levels_),
            round(r0, 3),
            round(float(u.levels_[-1].radius(0.9)), 3),
            dm,
            round(float(np.median(times)), 3),
        )
    table.notes.append(
        "The points are the map's own (random ones): near, so they join the nodes and the finer "
        "nodes they fall in; nothing is refitted. Before the finer levels were kept, 30 such "
        "updates took the room's level 1 from 42 to 36 nodes and the detail radius to 4.31."
    )
    return table


def _changed_floor(repeats: int) -> Table:
    from shapely.geometry import Point

    from hecmap.model import HECKohonen
    from hecmap.simulate import changed_world

    world = changed_world()
    m = HECKohonen(random_state=0).fit(world.log.points())
    new = world.new_log.points()
    x0, y0, x1, y1 = world.added[0].buffer(0.1).bounds
    at_box = (new[:, 0] > x0) & (new[:, 0] < x1) & (new[:, 1] > y0) & (new[:, 1] < y1)
    table = Table(
        title="update: the changed floor (box added in room D, room A's table removed)",
        columns=[
            "update with",
            "points",
            "seeded nodes",
            "divided",
            "removed",
            "nodes before",
            "after",
            "box points explained at p=0.9 (before -> after)",
            "max old-node move (m)",
            "median (m)",
            "update s",
        ],
    )
    before = float(np.mean(m.confidence(new[at_box]) <= 0.9))
    novel = new[m.confidence(new) > 0.9]
    table_zone = world.removed[0].buffer(0.15)
    runs: list[tuple[str, Any, FloatArray, dict[str, Any]]] = [
        ("the whole new run", m, new, {}),
        ("its novelty at p=0.9 (far=0.9)", m, novel, {"far": 0.9}),
    ]
    for name, base, pts, kw in runs:
        u, seconds = _timed_update(base, pts, repeats, **kw)
        st = u.last_update_
        after = float(np.mean(u.confidence(new[at_box]) <= 0.9))
        dm, med, _ = _moved(base, u)
        table.add(
            name,
            st.points,
            st.seeded_nodes,
            st.divided,
            st.removed,
            st.nodes_before,
            st.nodes_after,
            f"{before:.0%} -> {after:.0%}",
            dm,
            med,
            round(seconds, 3),
        )
        if "far" in kw:
            novelty_map = u
    on_table = [i for i, p in enumerate(novelty_map.means_) if table_zone.contains(Point(*p))]
    u, seconds = _timed_update(novelty_map, np.empty((0, 2)), repeats, gone=on_table)
    st = u.last_update_
    kept = np.setdiff1d(np.arange(novelty_map.means_.shape[0]), on_table)
    moves = np.linalg.norm(u.means_ - novelty_map.means_[kept], axis=1)
    after = float(np.mean(u.confidence(new[at_box]) <= 0.9))
    table.add(
        f"then gone= the {len(on_table)} nodes on the removed table",
        0,
        st.seeded_nodes,
        st.divided,
        st.removed,
        st.nodes_before,
        st.nodes_after,
        f"-> {after:.0%}",
        float(moves.max()),
        float(np.median(moves)),
        round(seconds, 3),
    )
    table.notes.append(
        "The whole run: near points train the nodes they reach (more data, so some divide); the "
        "novelty run feeds only points outside every 0.9 contour, which seed nodes (the box, the "
        "walls seen behind the removed table, and noise clusters a tracker's persistence test "
        "would drop) and move no old node. gone= nodes chosen by the table's known outline here."
    )
    return table


def run(quick: bool, data: Path) -> list[Table]:
    """Four tables; ``data`` is unused (the bundled room and floor only)."""
    del data
    seeds = [0] if quick else [0, 1, 2, 3, 4]
    repeats = 1 if quick else 3
    n_updates = 10 if quick else 30
    return [
        _shifted(seeds, repeats),
        _small(repeats),
        _repeated(n_updates),
        _changed_floor(repeats),
    ]


if __name__ == "__main__":
    main_for(run)
