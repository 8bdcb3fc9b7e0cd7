"""``bbw image``: a generated picture posed from files, checked against the picture itself.

Oracles: the rest pose gives back the input picture; a pose that translates
every handle by whole pixels gives the input shifted (np.roll); a pose file
and the same transforms through the library give the same picture. Errors
follow ``bbw weights``' contract (exit 2, one ``bbw: error:`` line, nothing
written).
"""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from bbweights.cli import main
from bbweights.deform import handle_transforms, stack_transforms
from bbweights.deform.image import ImageDeformer, read_png, write_png
from bbweights.examples import gingerbread_image
from bbweights.io import write_matrix
from bbweights.rig import Rig

from .test_bad_input import check_error

PNG = b"\x89PNG\r\n\x1a\n"
PAD = 10


def invoke(*args):
    return CliRunner().invoke(main, ["image", *[str(a) for a in args]])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A 96-pixel gingerbread picture on a padded canvas, its rig, and three poses."""
    d = tmp_path_factory.mktemp("image")
    ex = gingerbread_image(96)
    image = np.pad(ex.image, ((PAD, PAD), (PAD, PAD), (0, 0)))
    rig = Rig(joints=ex.rig.joints + PAD, bones=ex.rig.bones)
    write_png(d / "in.png", image)
    rig.to_file(d / "rig.tgf")
    write_matrix(d / "rest.dmat", np.tile([0.0, 0, 0, 1], (len(rig.bones), 1)))
    write_matrix(d / "pose.dmat", ex.pose)
    A = handle_transforms(rig)
    A[:, :, 2] = [6.0, -4.0]
    write_matrix(d / "shift.dmat", stack_transforms(A))     # (3 m, 2) stacked affines
    return d, image, rig, ex.pose


def diff(a, b):
    return np.abs(a.astype(int) - b.astype(int)).max(axis=2)


def test_rest_pose_gives_back_the_picture(files, tmp_path):
    d, image, _, _ = files
    out = tmp_path / "out.png"
    result = invoke(d / "in.png", "--handles", d / "rig.tgf", "--pose", d / "rest.dmat", "-o", out,
                    "--weights-figure", tmp_path / "w.png", "--before-after", tmp_path / "ba.png")
    assert result.exit_code == 0, result.output
    assert str(out) in result.stdout and "10 handles" in result.stdout
    got = read_png(out)
    assert got.shape == image.shape and diff(got, image).max() <= 1
    for fig in ("w.png", "ba.png"):
        assert (tmp_path / fig).read_bytes()[:8] == PNG


def test_translation_pose_shifts_the_picture(files, tmp_path):
    d, image, _, _ = files
    out = tmp_path / "out.png"
    result = invoke(d / "in.png", "--handles", d / "rig.tgf", "--pose", d / "shift.dmat", "-o", out, "-q")
    assert result.exit_code == 0, result.output
    assert result.stderr == ""
    delta = diff(read_png(out), np.roll(image, (-4, 6), axis=(0, 1)))
    assert delta.max() <= 1 and (delta == 0).mean() > 0.999


def test_pose_file_matches_the_library(files, tmp_path):
    d, image, rig, pose = files
    out = tmp_path / "out.png"
    result = invoke(d / "in.png", "--handles", d / "rig.tgf", "--pose", d / "pose.dmat", "-o", out, "-q",
                    "--background", "#ffffff", "--fit")
    assert result.exit_code == 0, result.output
    assert "top-left corner at" in result.stdout
    deformer = ImageDeformer(image, rig)
    want = deformer.deform(handle_transforms(deformer.rig, rotations=pose), fit=True, fill="#ffffff")
    got = read_png(out)
    assert np.array_equal(got, want.image)
    assert (got[:, :, 3] == 255).all() and diff(got, want.image).max() == 0


# ---------------------------------------------------------------------- errors
def not_a_png(d, tmp):
    (tmp / "fake.png").write_text("GIF89a")
    return [tmp / "fake.png", "--handles", d / "rig.tgf", "--pose", d / "rest.dmat"], [r"fake\.png", "not a PNG"]


def no_silhouette(d, tmp):
    write_png(tmp / "empty.png", np.zeros((40, 40, 4), np.uint8))
    return [tmp / "empty.png", "--handles", d / "rig.tgf", "--pose", d / "rest.dmat"], \
        [r"empty\.png", "no silhouette found"]


def handle_outside(d, tmp):
    Rig(joints=[[60.0, 60.0], [2.0, 2.0]]).to_file(tmp / "out.tgf")
    write_matrix(tmp / "t.dmat", np.zeros((2, 2)))
    return [d / "in.png", "--handles", tmp / "out.tgf", "--pose", tmp / "t.dmat"], \
        [r"out\.tgf", r"handle 1 \(point, joint 1\) .* outside", "pixel coordinates"]


def pose_shape_mismatch(d, tmp):
    write_matrix(tmp / "bad.dmat", np.zeros((3, 4)))
    return [d / "in.png", "--handles", d / "rig.tgf", "--pose", tmp / "bad.dmat"], \
        [r"bad\.dmat", r"\(10, 4\)", "3 x 4"]


def output_not_png(d, tmp):
    return [d / "in.png", "--handles", d / "rig.tgf", "--pose", d / "rest.dmat", "--weights-figure",
            tmp / "w.jpg"], [r"--weights-figure", r"\.png"]


def output_is_input(d, tmp):
    return [d / "in.png", "--handles", d / "rig.tgf", "--pose", d / "rest.dmat", "--before-after",
            d / "in.png"], ["--before-after", "the input picture"]


def bad_background(d, tmp):
    return [d / "in.png", "--handles", d / "rig.tgf", "--pose", d / "rest.dmat", "--background", "blue"], \
        ["--background blue", "#rrggbb"]


CASES = [not_a_png, no_silhouette, handle_outside, pose_shape_mismatch, output_not_png, output_is_input,
         bad_background]


@pytest.mark.parametrize("case", CASES, ids=[c.__name__ for c in CASES])
def test_errors_are_one_line_and_write_nothing(case, files, tmp_path):
    d = files[0]
    args, patterns = case(d, tmp_path)
    out = tmp_path / "out.png"
    result = invoke(*args, "-o", out)
    check_error(result, out, *patterns, quiet=False)
    assert not (tmp_path / "w.jpg").exists()


def test_help_names_the_coordinates():
    result = CliRunner().invoke(main, ["image", "--help"])
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    assert "y down" in text and "top-left corner" in text and "--weights-figure" in text
