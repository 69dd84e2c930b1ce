"""The report's convention: the annex .sk converts to the annex BVH, and back."""

import numpy as np
import pytest

from zzavatar_addon.core.bvh_format import read_bvh
from zzavatar_addon.core.convert import bvh_to_sk, sk_to_bvh
from zzavatar_addon.core.errors import ZZError
from zzavatar_addon.core.sk_format import parse_sk, read_sk

from zzavatar_addon.core.skeleton import z_up_to_y_up

from ..conftest import SAMPLES, shared_data_dir, shared_file

# sample_assets/annex/ holds the annex files as printed in the report, with two corrections:
# - the printed BVH's braces are unbalanced across its page breaks: WAIST belongs inside TORSO
#   (the issue and the report's text: "TORSO is the BVH root, WAIST a child of it");
# - the printed HEAD End Site reads "0.154500 0.016200"; the .sk gives 0.1162 (HEAD z 1.8707 minus
#   NECK z 1.7545), so 0.016200 was a typo for 0.116200.
TYPOS = {("HEAD", "end_site", 2): (0.0162, 0.1162)}


def test_annex_sk_converts_to_annex_bvh_offsets():
    ours = sk_to_bvh(read_sk(SAMPLES / "annex" / "annex.sk"))
    annex = read_bvh(SAMPLES / "annex" / "annex.bvh")
    assert sorted(ours.names) == sorted(annex.names)
    for joint in annex.joints:
        mine = ours.joints[ours.index[joint.name]]
        parent = lambda b, j: None if j.parent < 0 else b.joints[j.parent].name
        assert parent(ours, mine) == parent(annex, joint), joint.name
        assert mine.channels == joint.channels, joint.name
        np.testing.assert_allclose(mine.offset, joint.offset, atol=1e-4, err_msg=joint.name)
        assert (mine.end_site is None) == (joint.end_site is None)
        if joint.end_site is not None:
            np.testing.assert_allclose(mine.end_site, joint.end_site, atol=1e-4, err_msg=joint.name)
    (name, _, axis), (printed, corrected) = next(iter(TYPOS.items()))
    assert abs(ours.joints[ours.index[name]].end_site[axis] - corrected) < 1e-4
    assert abs(ours.joints[ours.index[name]].end_site[axis] - printed) > 0.05


def test_bvh_back_to_sk_gives_the_annex_skeleton():
    sk = read_sk(SAMPLES / "annex" / "annex.sk")
    back = bvh_to_sk(read_bvh(SAMPLES / "annex" / "annex.bvh"))
    assert sorted(back.names) == sorted(sk.names)
    for name in sk.names:
        assert back.parent(name) == sk.parent(name)
        np.testing.assert_allclose(back.position(name), sk.position(name), atol=1e-6)


def test_sk_to_bvh_to_sk_is_identity_on_positions():
    sk = read_sk(SAMPLES / "annex" / "annex.sk")
    back = bvh_to_sk(sk_to_bvh(sk))
    for name in sk.names:
        np.testing.assert_allclose(back.position(name), sk.position(name), atol=1e-12)


def test_bvh_to_sk_at_a_frame_uses_forward_kinematics():
    bvh = read_bvh(shared_file("bvh", "cmu_01_01.bvh"))
    rest, posed = bvh_to_sk(bvh, z_up=False), bvh_to_sk(bvh, frame=100, z_up=False)
    heads = bvh.fk(100)[0][0]
    np.testing.assert_allclose(posed.position("ROOT"), heads[0])
    assert not np.allclose(rest.positions, posed.positions)
    with pytest.raises(ZZError, match="out of range"):
        bvh_to_sk(bvh, frame=bvh.frame_count)


def test_root_only_skeleton_is_refused():
    sk = parse_sk("sk s\nn 1\nj R\nv 0 0 0\np null\nc null\n")
    with pytest.raises(ZZError, match="no bone"):
        sk_to_bvh(sk)


def _real_bvh_files():
    """Every BVH in ../shared/data/bvh, or one parameter that skips when the folder is absent."""
    base = shared_data_dir()
    files = sorted((base / "bvh").glob("*.bvh")) if base is not None else []
    if not files:
        return [pytest.param(None, marks=pytest.mark.skip(reason="no ../shared/data/bvh"))]
    return [pytest.param(p, id=p.name) for p in files]


def _points(bvh, frame):
    """Heads and End Sites (name -> point) of a BVH at rest or at a frame, in its own axes."""
    heads, _, ends = (a[0] for a in bvh.fk(frame)) if frame is not None else (
        bvh.rest_heads(), None, None)
    if frame is None:
        ends = np.full_like(heads, np.nan)
        for i, j in enumerate(bvh.joints):
            if j.end_site is not None:
                ends[i] = heads[i] + j.end_site
    return heads, ends


@pytest.mark.parametrize("path", _real_bvh_files())
@pytest.mark.parametrize("at", ["rest", "middle frame"])
def test_bvh2sk_keeps_every_joint_and_sk2bvh_gives_it_back(path, at, tmp_path):
    """bvh2sk then sk2bvh through the command line: every BVH joint head and End Site is a .sk
    joint position (each bone's head is its .sk parent joint), and the BVH written back has
    every joint's head and End Site where the original has them."""
    from zzavatar_addon.__main__ import main
    bvh = read_bvh(path)
    frame = None if at == "rest" else bvh.frame_count // 2
    args = ["bvh2sk", str(path), "-o", str(tmp_path / "sk"), "--up", "Y"]
    assert main(args + ([] if frame is None else ["--frame", str(frame)])) == 0
    sk = read_sk(tmp_path / "sk" / (path.stem + ".sk"))
    heads, ends = _points(bvh, frame)
    tol = 1e-5 * np.ptp(heads, axis=0).max()
    wanted = np.vstack([heads, ends[~np.isnan(ends[:, 0])]])
    lost = [p for p in wanted if np.linalg.norm(sk.positions - p, axis=1).min() > tol]
    assert not lost, f"{len(lost)} of {len(wanted)} BVH joint points lost in the .sk"
    for i, name in enumerate(bvh.names):
        np.testing.assert_allclose(sk.position(sk.parent(name)), heads[i], atol=tol, err_msg=name)
        if bvh.joints[i].end_site is not None:
            np.testing.assert_allclose(sk.position(name), ends[i], atol=tol, err_msg=name)
    assert main(["sk2bvh", str(tmp_path / "sk" / (path.stem + ".sk")), "-o", str(tmp_path / "bvh")]) == 0
    back = read_bvh(tmp_path / "bvh" / (path.stem + ".bvh"))
    back_heads, back_ends = _points(back, None)
    back_heads, back_ends = z_up_to_y_up(back_heads), z_up_to_y_up(back_ends)
    for i, name in enumerate(bvh.names):
        np.testing.assert_allclose(back_heads[back.index[name]], heads[i], atol=tol, err_msg=name)
        if bvh.joints[i].end_site is not None:
            np.testing.assert_allclose(back_ends[back.index[name]], ends[i], atol=tol, err_msg=name)
