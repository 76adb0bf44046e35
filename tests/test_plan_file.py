"""The plan file declares every row a corrected waypoint was projected with: an independent QP
(DAQP) built from the file alone reproduces each corrected centre as the projection of eq. (12-16)
of the straight one, with the rows the file declares beyond the paper's."""

import json

import numpy as np
import pytest
from qpsolvers import solve_qp
from scipy.spatial.transform import Rotation

from vsplan.generate import random_scenario
from vsplan.scenario import scenario_to_toml
from vsplan_cli.main import main


def paper_rows(plan_file, waypoint):
    """Eq. (13)-(16) and the depth rows, ``G t <= h`` in the camera centre ``t``, from the pinhole
    model written here: ``u = fx X / Z + skew Y / Z + cx``, ``v = fy Y / Z + cy`` with ``[X, Y, Z] =
    R^T (M - t)``, each point ``m_u`` / ``m_v`` px inside, at least ``depth_min_m`` deep."""
    c = plan_file["camera"]
    R = Rotation.from_rotvec(waypoint["planned"]["rotvec"]).as_matrix()
    m_u, m_v = waypoint["margins_px"]["u"], waypoint["margins_px"]["v"]
    r1, r2, r3 = R[:, 0], R[:, 1], R[:, 2]
    G, h = [], []
    for M in np.array(plan_file["target_points_world"], dtype=float):
        u_row, v_row = c["fx"] * r1 + c.get("skew", 0.0) * r2, c["fy"] * r2
        for a, centre, size, m in ((u_row, c["cx"], c["width"], m_u), (v_row, c["cy"], c["height"], m_v)):
            low, high = a + (centre - m) * r3, a + (centre - size + m) * r3  # both . (M - t) >= 0 / <= 0
            G += [low, -high]
            h += [low @ M, -high @ M]
        G.append(r3)
        h.append(r3 @ M - plan_file["depth_min_m"])
    return np.array(G), np.array(h)


def reproduce(plan_file):
    """The largest distance [m] between a corrected centre of the file and DAQP's projection of
    its straight centre on the paper's rows and the declared ones; and how many declared rows
    there were."""
    worst, declared = 0.0, 0
    for w in plan_file["waypoints"]:
        if not w["corrected"]:
            continue
        G, h = paper_rows(plan_file, w)
        for rows in w["rows"]:
            G, h = np.vstack([G, rows["G"]]), np.concatenate([h, rows["h"]])
            declared += len(rows["h"])
        t_straight = np.array(w["straight"]["position"], dtype=float)
        t = solve_qp(np.eye(3), -t_straight, G, h, solver="daqp")
        worst = max(worst, float(np.linalg.norm(t - np.array(w["planned"]["position"]))))
    return worst, declared


@pytest.mark.parametrize("name", ["paper", "random_s22_001"])
def test_an_independent_qp_reproduces_every_corrected_waypoint_from_the_plan_file(tmp_path, capsys, name):
    """``random_s22_001``: the plan keeps markers 2 and 4 apart with separation rows (without
    them, its corrected centres are up to 0.46 m from the paper's projection); ``paper``: none.
    Both with the paper's method (each waypoint projected on its own)."""
    spec = name
    if name.startswith("random"):
        spec = str(tmp_path / f"{name}.toml")
        (tmp_path / f"{name}.toml").write_text(scenario_to_toml(random_scenario(22, 1)))
    out = tmp_path / "plan.json"
    assert main(["plan", spec, "--method", "waypoint", "--out", str(out)]) == 0
    capsys.readouterr()
    plan_file = json.loads(out.read_text())
    assert plan_file["summary"]["method"] == "waypoint"
    worst, declared = reproduce(plan_file)
    assert worst < 1e-6  # the planner's projections are exact (KKT-verified) to far below this
    assert (declared > 0) == (name != "paper")


def test_a_whole_path_plan_keeps_every_row_its_file_declares(tmp_path, capsys):
    """With ``method = "path"`` (the default) a corrected centre is the whole-path QP's optimum, not
    a projection of its own; it still keeps, to the QP's accuracy, the paper's rows with the
    margins the file gives and every declared row (``random_s22_001``: the separation rows)."""
    path = tmp_path / "random_s22_001.toml"
    path.write_text(scenario_to_toml(random_scenario(22, 1)))
    out = tmp_path / "plan.json"
    assert main(["plan", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    plan_file = json.loads(out.read_text())
    assert plan_file["summary"]["method"] == "path"
    corrected = [w for w in plan_file["waypoints"] if w["corrected"]]
    assert corrected and any(w["rows"] for w in corrected)
    for w in corrected:
        G, h = paper_rows(plan_file, w)
        for rows in w["rows"]:
            G, h = np.vstack([G, rows["G"]]), np.concatenate([h, rows["h"]])
        t = np.array(w["planned"]["position"], dtype=float)
        # rows of unit-scale normals in metres: the QP's primal tolerance is far below 1e-6
        assert np.all(G @ t - h <= 1e-6 * np.maximum(1.0, np.linalg.norm(G, axis=1))), w["index"]
