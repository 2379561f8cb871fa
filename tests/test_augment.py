"""The crop plan of data/augment.py (paper V-E, DESIGN.md section 4), checked against its definition."""

from __future__ import annotations

import numpy as np
import pytest

from mdarqn_cli.data.augment import AugmentationPlan, apply_crop, centre_box, crop_batch, make_plan, to_network_input


def coordinate_frames(n: int = 8) -> np.ndarray:
    """Frames whose pixel (k, y, x) holds a unique code, so a crop reveals exactly where it was cut."""
    k, y, x = np.meshgrid(np.arange(n), np.arange(240), np.arange(320), indexing="ij")
    return (k * 1_000_000 + y * 1000 + x).astype(np.int64)


def test_centre_box_is_61_21():
    assert centre_box() == (61, 21)  # (320 - 198) / 2 = 61, (240 - 198) / 2 = 21


def test_crop_cuts_the_box_and_mirror_really_mirrors():
    f = coordinate_frames()
    crop = apply_crop(f, 10, 20, False)
    assert crop.shape == (8, 198, 198)
    assert crop[3, 0, 0] == 3_000_000 + 20 * 1000 + 10
    assert crop[3, 197, 197] == 3_000_000 + 217 * 1000 + 207
    mirrored = apply_crop(f, 10, 20, True)
    # Column j of the mirror is column 197 - j of the plain crop, rows unchanged.
    assert mirrored[5, 7, 0] == 5_000_000 + 27 * 1000 + 207
    assert np.array_equal(mirrored, crop[..., ::-1])
    assert not np.array_equal(mirrored, crop)


def test_plan_shares_box_and_mirror_between_s_and_s_next():
    rng = np.random.default_rng(0)
    plan = make_plan(np.arange(50), augment=True, rng=rng)
    s, s_next = coordinate_frames(), coordinate_frames() + 500_000_000  # two different states
    for i in range(len(plan)):
        x0, y0, m = int(plan.x0[i]), int(plan.y0[i]), bool(plan.mirror[i])
        cs, cn = apply_crop(s, x0, y0, m), apply_crop(s_next, x0, y0, m)
        # The same pixels of s and s': the codes differ exactly by the offset, in all 8 frames.
        assert np.array_equal(cn - cs, np.full_like(cs, 500_000_000))
        # One box for all 8 frames: frame k is frame 0 plus k * 1e6.
        assert np.array_equal(cs - cs[0], np.broadcast_to(np.arange(8)[:, None, None] * 1_000_000, cs.shape))


def test_plan_pairs_plain_and_mirrored_and_stays_inside_the_frame():
    rng = np.random.default_rng(1)
    plan = make_plan(np.arange(500), augment=True, rng=rng)
    assert len(plan) == 1000
    assert np.array_equal(plan.step, np.repeat(np.arange(500), 2))
    assert np.array_equal(plan.mirror, np.tile([False, True], 500))
    assert plan.x0.min() >= 0 and plan.x0.max() <= 320 - 198
    assert plan.y0.min() >= 0 and plan.y0.max() <= 240 - 198
    # Uniform boxes: over 1000 draws both extremes of x0 (0..122) and y0 (0..42) occur.
    assert plan.y0.min() == 0 and plan.y0.max() == 42
    f = coordinate_frames(1)
    for i in range(len(plan)):
        c = apply_crop(f, int(plan.x0[i]), int(plan.y0[i]), bool(plan.mirror[i]))
        assert c.shape == (1, 198, 198)
    plan.validate(n_steps=500)
    with pytest.raises(ValueError):
        plan.validate(n_steps=100)


def test_without_the_mirror_the_same_boxes_and_no_flag():
    """`augment.mirror: false` (issue 11's deviation): the boxes the paper's plan draws, none mirrored."""
    paper = make_plan(np.arange(40), augment=True, rng=np.random.default_rng(3))
    plain = make_plan(np.arange(40), augment=True, rng=np.random.default_rng(3), mirror=False)
    assert np.array_equal(paper.mirror, np.tile([False, True], 40)) and not plain.mirror.any()
    assert all(np.array_equal(getattr(paper, k), getattr(plain, k)) for k in ("step", "x0", "y0"))


def test_the_mirror_key_leaves_the_papers_augment_fingerprint():
    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.stages.augment import config_slice

    assert config_slice(resolve(None), 1) == {"augment": True, "seed": 0}  # as before the key existed
    assert config_slice(resolve(None, overrides=["augment.mirror=false"]), 1)["mirror"] is False


def test_max_shift_keeps_every_box_near_the_centre_crop():
    """`augment.max_shift: N` (issue 11's deviation): boxes within N pixels of the centre crop's (61, 21) on both
    axes, clipped to the frame (vertically the frame leaves only 21 either way), every offset in range drawn."""
    plan = make_plan(np.arange(2000), augment=True, rng=np.random.default_rng(4), max_shift=10)
    assert plan.x0.min() == 51 and plan.x0.max() == 71 and plan.y0.min() == 11 and plan.y0.max() == 31
    assert len(set(plan.x0.tolist())) == 21 and np.array_equal(plan.mirror, np.tile([False, True], 2000))
    wide = make_plan(np.arange(2000), augment=True, rng=np.random.default_rng(4), max_shift=30)
    assert (wide.x0.min(), wide.x0.max(), wide.y0.min(), wide.y0.max()) == (31, 91, 0, 42)
    still = make_plan(np.arange(5), augment=True, rng=np.random.default_rng(4), max_shift=0)
    assert set(still.x0) == {61} and set(still.y0) == {21}  # no shift: the centre crop and its mirror
    with pytest.raises(ValueError):
        make_plan(np.arange(5), augment=True, rng=np.random.default_rng(4), max_shift=-1)


def test_the_max_shift_key_leaves_the_papers_fingerprint_and_is_validated():
    from mdarqn_cli.config import ConfigError, resolve
    from mdarqn_cli.protocol.stages.augment import config_slice

    assert "max_shift" not in config_slice(resolve(None), 1)
    assert config_slice(resolve(None, overrides=["augment.max_shift=12"]), 1)["max_shift"] == 12
    with pytest.raises(ConfigError, match="max_shift"):
        resolve(None, overrides=["augment.max_shift=-3"])


def test_no_augmentation_is_one_centre_crop():
    plan = make_plan([3, 4, 5], augment=False, rng=np.random.default_rng(2))
    assert list(plan.step) == [3, 4, 5]
    assert set(plan.x0) == {61} and set(plan.y0) == {21} and not plan.mirror.any()


def test_boxes_outside_the_frame_are_refused(tmp_path):
    bad = AugmentationPlan(step=np.array([0]), x0=np.array([123]), y0=np.array([0]), mirror=np.array([False]))
    with pytest.raises(ValueError, match="leaves"):
        bad.validate()
    good = make_plan(np.arange(4), augment=True, rng=np.random.default_rng(3))
    good.save(tmp_path / "plan.npz")
    back = AugmentationPlan.load(tmp_path / "plan.npz")
    for name in ("step", "x0", "y0", "mirror"):
        assert np.array_equal(getattr(back, name), getattr(good, name))


def test_crop_batch_one_box_per_sample():
    f = np.stack([coordinate_frames(2), coordinate_frames(2) + 7])
    out = crop_batch(f, np.array([0, 122]), np.array([42, 0]), np.array([False, True]))
    assert out.shape == (2, 2, 198, 198) and out.flags["C_CONTIGUOUS"]
    assert out[0, 1, 0, 0] == 1_000_000 + 42 * 1000 + 0
    assert out[1, 0, 0, 0] == 0 * 1_000_000 + 0 * 1000 + (122 + 197) + 7  # mirrored: left column = last


def test_network_input_scaling():
    gray = np.array([0, 51, 255], dtype=np.uint8)
    assert np.allclose(to_network_input(gray, "gray", 4000), [0.0, 0.2, 1.0])
    depth = np.array([0, 1000, 4000, 9000], dtype=np.uint16)
    assert np.allclose(to_network_input(depth, "depth", 4000), [0.0, 0.25, 1.0, 1.0])
    assert to_network_input(depth, "depth", 4000).dtype == np.float32
