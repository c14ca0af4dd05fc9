"""Waypoint planning on an occupancy grid of the known map.

The grid holds, per cell, the exact clearance to the nearest wall or obstacle; a cell
is free when the robot (radius plus margin) fits there. A path is a shortest path on
the 8-connected free cells (Dijkstra, scipy's C implementation, from the start cell),
then string-pulled: each vertex is joined straight to the farthest later vertex whose
segment keeps the robot's clearance. A goal in plain sight skips the search.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from sim.errors import CommandRejected
from sim.geometry import Clearance
from sim.robot import RADIUS
from sim.types import Bounds, Obstacle, Wall

XY = tuple[float, float]

#: Extra room kept between the robot's circle and any wall, metres.
MARGIN = 0.05


class GridPlanner:
    """Plans collision-free polylines between map points for a round robot.

    The grid covers ``bounds``; ``walls`` and ``obstacles`` are the solids (a world's).
    """

    def __init__(
        self,
        bounds: Bounds,
        walls: Sequence[Wall],
        obstacles: Sequence[Obstacle] = (),
        *,
        radius: float = RADIUS,
        margin: float = MARGIN,
        resolution: float = 0.05,
    ) -> None:
        self.inflation = radius + margin
        self.radius, self.margin = radius, margin
        self.walls, self.obstacles = tuple(walls), tuple(obstacles)
        self.resolution = resolution
        self.bounds = bounds
        self.clearance = Clearance(walls, obstacles)
        b = self.bounds
        self.nx = max(1, math.ceil((b.xmax - b.xmin) / resolution))
        self.ny = max(1, math.ceil((b.ymax - b.ymin) / resolution))
        xs = b.xmin + (np.arange(self.nx) + 0.5) * resolution
        ys = b.ymin + (np.arange(self.ny) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys)  # shape (ny, nx): row = y index
        self._cell_clearance = self.clearance(gx, gy)
        self.free = self._cell_clearance >= self.inflation
        self._graph = self._build_graph()
        _, self._component = connected_components(self._graph, directed=False)

    # --- grid ------------------------------------------------------------------------

    def _build_graph(self) -> csr_matrix:
        """8-connected graph of free cells; diagonal moves only past two free neighbours."""
        free = self.free
        ny, nx = free.shape
        index = np.arange(ny * nx).reshape(ny, nx)
        rows, cols, weights = [], [], []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = free[max(0, -dy) : ny - max(0, dy), max(0, -dx) : nx - max(0, dx)]
            src = (slice(max(0, -dy), ny - max(0, dy)), slice(max(0, -dx), nx - max(0, dx)))
            dst = (slice(max(0, dy), ny - max(0, -dy)), slice(max(0, dx), nx - max(0, -dx)))
            ok = a & free[dst]
            if dx and dy:  # no corner cutting
                ok &= free[src[0], dst[1]] & free[dst[0], src[1]]
            rows.append(index[src][ok])
            cols.append(index[dst][ok])
            weights.append(np.full(int(ok.sum()), math.hypot(dx, dy) * self.resolution))
        r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
        n = ny * nx
        return csr_matrix(
            (np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)
        )

    def cell(self, p: XY) -> tuple[int, int]:
        """``(row, col)`` of the cell holding ``p`` (clamped to the grid)."""
        b = self.bounds
        col = int(np.clip((p[0] - b.xmin) / self.resolution, 0, self.nx - 1))
        row = int(np.clip((p[1] - b.ymin) / self.resolution, 0, self.ny - 1))
        return row, col

    def center(self, row: int, col: int) -> XY:
        """Map coordinates of a cell's centre."""
        b = self.bounds
        return (b.xmin + (col + 0.5) * self.resolution, b.ymin + (row + 0.5) * self.resolution)

    def _nearest_free(self, p: XY, within: float) -> int | None:
        """Flat index of the free cell nearest to ``p`` within ``within`` metres, if any."""
        row, col = self.cell(p)
        k = math.ceil(within / self.resolution)
        r0, r1 = max(0, row - k), min(self.ny, row + k + 1)
        c0, c1 = max(0, col - k), min(self.nx, col + k + 1)
        window = self.free[r0:r1, c0:c1]
        if not window.any():
            return None
        rr, cc = np.nonzero(window)
        cx, cy = self.center(r0, c0)
        d = np.hypot(cx + cc * self.resolution - p[0], cy + rr * self.resolution - p[1])
        i = int(np.argmin(d))
        if d[i] > within:
            return None
        return int((rr[i] + r0) * self.nx + cc[i] + c0)

    # --- checks and planning ---------------------------------------------------------

    def check_goal(self, p: XY, label: str = "waypoint") -> None:
        """Raise :class:`CommandRejected` unless the robot can stand at ``p``."""
        b = self.bounds
        x, y = p
        if not (b.xmin <= x <= b.xmax and b.ymin <= y <= b.ymax):
            raise CommandRejected(
                f"{label} ({x:.2f}, {y:.2f}) is outside the map: expected x in "
                f"[{b.xmin:.2f}, {b.xmax:.2f}] and y in [{b.ymin:.2f}, {b.ymax:.2f}]"
            )
        c = self.clearance.at(x, y)
        if c < self.inflation:
            where = "inside a wall or obstacle" if c <= 0 else f"{c:.2f} m from a wall or obstacle"
            raise CommandRejected(
                f"{label} ({x:.2f}, {y:.2f}) is {where}: the robot needs "
                f"{self.inflation:.2f} m of clearance (its radius plus a margin)"
            )

    def segment_clear(self, a: XY, b: XY, required: float | None = None) -> bool:
        """True when the robot keeps ``required`` (default: full) clearance along ``a``-``b``."""
        need = self.inflation if required is None else required
        return self.clearance.segment(a, b, self.resolution / 2) >= need - 1e-6

    def plan(self, start: XY, goal: XY, label: str = "waypoint") -> list[XY]:
        """A smoothed collision-free polyline from ``start`` to ``goal`` (both included).

        A start inside the inflated zone (the robot pushed near a wall) is allowed: the
        path leaves it without getting closer to the wall. Raises :class:`CommandRejected`
        for a goal the robot cannot stand at or reach.
        """
        self.check_goal(goal, label)
        # Leaving a tight spot: never require more clearance than the start has.
        first_need = min(self.inflation, self.clearance.at(*start))
        if self.segment_clear(start, goal, first_need):
            return [start, goal]
        start_node = self._nearest_free(start, within=1.0)
        goal_node = self._nearest_free(goal, within=2 * self.resolution)
        if start_node is None or goal_node is None:
            raise CommandRejected(
                f"no path to {label} ({goal[0]:.2f}, {goal[1]:.2f}): the robot at "
                f"({start[0]:.2f}, {start[1]:.2f}) has no free space around it"
            )
        if self._component[start_node] != self._component[goal_node]:
            raise CommandRejected(
                f"no path to {label} ({goal[0]:.2f}, {goal[1]:.2f}) from "
                f"({start[0]:.2f}, {start[1]:.2f}): it is walled off"
            )
        _, pred = dijkstra(self._graph, indices=start_node, return_predecessors=True)
        nodes = [goal_node]
        while nodes[-1] != start_node:
            nodes.append(int(pred[nodes[-1]]))
        cells = [self.center(*divmod(n, self.nx)) for n in reversed(nodes)]
        return self._smooth([start, *cells, goal], first_need)

    def _smooth(self, points: list[XY], first_need: float) -> list[XY]:
        """Greedy string pulling: keep only the vertices a straight segment cannot skip."""
        out = [points[0]]
        i = 0
        while i < len(points) - 1:
            need = first_need if i == 0 else None
            j = len(points) - 1
            while j > i + 1 and not self.segment_clear(points[i], points[j], need):
                j -= 1
            out.append(points[j])
            i = j
        return out
