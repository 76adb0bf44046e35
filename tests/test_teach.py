"""Teaching views from images: the pose estimated from a rendered image, and the errors."""

import re
import subprocess
import sys
from importlib import resources

import cv2
import numpy as np
import pytest

from vsplan.errors import InputError
from vsplan.planning.uncertainty import plan_scenario
from vsplan.rotations import rotation_angle
from vsplan.scenario import load_scenario as library_load_scenario
from vsplan_sim.snapshot import render_view, write_png
from vsplan_sim.teach import load_scenario


def taught_paper(tmp_path, initial='image = "initial.png"', desired='image = "desired.png"'):
    """`paper` with its views replaced by the given TOML lines, in ``tmp_path``."""
    text = (resources.files("vsplan.scenarios") / "paper.toml").read_text()
    text = re.sub(r"\[initial\]\n(.*\n)*?\n", f"[initial]\n{initial}\n\n", text, count=1)
    text = re.sub(r"\[desired\]\n(.*\n)*?\n", f"[desired]\n{desired}\n\n", text, count=1)
    path = tmp_path / "taught.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """The rendered images of `paper`'s two views, as `vsplan snapshot` writes them."""
    folder = tmp_path_factory.mktemp("images")
    paper = library_load_scenario("paper")
    for view in ("initial", "desired"):
        write_png(folder / f"{view}.png", render_view(paper, view))
    return folder


def test_views_taught_from_images_give_the_poses_and_the_plan(images):
    """The poses estimated from the images are the scenario's to the estimation error (a few
    mm and mrad at 1.5 and 3 m), and so is the plan made from them."""
    paper = library_load_scenario("paper")
    taught = load_scenario(taught_paper(images))
    for view, mm, mrad in (("initial", 3.0, 2.0), ("desired", 8.0, 3.0)):
        true, estimated = getattr(paper, f"T_wc_{view}"), getattr(taught, f"T_wc_{view}")
        assert np.linalg.norm(estimated.t - true.t) < mm * 1e-3, view
        assert rotation_angle(true.R.T @ estimated.R) < mrad * 1e-3, view
        assert np.linalg.norm(estimated.t - true.t) > 1e-6  # estimated, not copied
    sigma = np.linspace(0.0, 1.0, 501)
    _, t_true = plan_scenario(paper).poses(sigma)
    _, t_taught = plan_scenario(taught).poses(sigma)
    assert np.linalg.norm(t_taught - t_true, axis=1).max() < 8e-3


def test_an_image_without_the_target_is_named(images, tmp_path):
    grey = np.full((512, 512, 3), 92, dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "initial.png"), grey)
    (tmp_path / "desired.png").write_bytes((images / "desired.png").read_bytes())
    expected = r"initial\.image = '.*initial\.png': expected an image in which every target point is found"
    with pytest.raises(InputError, match=expected + ": point 0 not found"):
        load_scenario(taught_paper(tmp_path))


@pytest.mark.parametrize(
    ("initial", "message"),
    [
        ('image = "nothing.png"', r"initial\.image = '.*nothing\.png': expected a readable image file"),
        (
            'image = "small.png"',
            r"initial\.image = '.*small\.png': expected an image of the camera's 512 x 512 px",
        ),
        (
            'image = "initial.png"\nposition = [0.0, -1.5, 0.0]',
            r"initial\.position = .*: expected no pose beside",
        ),
    ],
)
def test_bad_images_are_input_errors(images, tmp_path, initial, message):
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((100, 120, 3), dtype=np.uint8))
    for view in ("initial", "desired"):
        (tmp_path / f"{view}.png").write_bytes((images / f"{view}.png").read_bytes())
    with pytest.raises(InputError, match=message):
        load_scenario(taught_paper(tmp_path, initial=initial))


def test_the_library_alone_says_who_teaches_images(images):
    expected = r"initial\.image = .*: expected a pose: a view is taught from an image by the simulator"
    with pytest.raises(InputError, match=expected):
        library_load_scenario(taught_paper(images))


def test_cli_plans_from_images_and_names_a_bad_one(images, tmp_path):
    ok = subprocess.run(
        [sys.executable, "-m", "vsplan_cli.main", "plan", str(taught_paper(images)), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    cv2.imwrite(str(tmp_path / "initial.png"), np.zeros((512, 512, 3), dtype=np.uint8))
    bad = subprocess.run(
        [sys.executable, "-m", "vsplan_cli.main", "plan", str(taught_paper(tmp_path))],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
    assert "initial.image" in bad.stderr and "point 0 not found" in bad.stderr
