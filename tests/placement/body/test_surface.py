"""Surface pools and wearability zones: geometry on the capsules, rigid motion, the
acceleration of the sensor's own point, symmetric sampled pools, zones honoured by every
strategy, the command line with a heat map."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.api import prepare, select_sensors
from placement.body.imu import finite_difference_acceleration, synthesize
from placement.body.motion import Motion
from placement.body.pools import ZONES, pool_from_spec, surface_pool, zone_constraints, zone_members
from placement.body.skeleton import Skeleton
from placement.body.surface import (
    LEVELS,
    SEGMENT_OF_JOINT,
    all_surface_sites,
    mirror_name,
    surface_site,
)
from placement.cli import main
from placement.core.constraints import Constraints
from placement.core.errors import InputError
from placement.core.sites import SitePool
from tests.strategies.test_strategy_correctness import SEARCHES

BODY = Skeleton(height=1.62, scale={"girth": 1.1, "arm": 0.95})


def _axis_and_radius(site):
    seg = SEGMENT_OF_JOINT[site.joint]
    bones = BODY.bone_offsets()
    bone = bones[seg.child] if seg.child >= 0 else np.asarray(seg.axis) * seg.length * BODY.height
    return bone, seg.radius * BODY.height * 1.1


def test_surface_points_lie_on_their_capsule_at_the_stated_place():
    sites = all_surface_sites()
    assert len(sites) == 24 * 5 * 4 and len({s.name for s in sites}) == len(sites)
    offsets = BODY.site_offsets(SitePool(sites))
    for site, off in zip(sites, offsets):
        bone, radius = _axis_and_radius(site)
        axis = bone / np.linalg.norm(bone)
        along = off @ axis / np.linalg.norm(bone)
        radial = off - (off @ axis) * axis
        assert along == pytest.approx(site.surface[0], abs=1e-9), site.name
        assert np.linalg.norm(radial) == pytest.approx(radius, rel=1e-9), site.name
        # on the named side: the radial direction is the side's direction off the bone
        side = np.asarray(site.surface[1:])
        side = side - (side @ axis) * axis
        np.testing.assert_allclose(
            radial / np.linalg.norm(radial), side / np.linalg.norm(side), atol=1e-9
        )


def _motion(t: int = 90, seed: int = 0) -> Motion:
    rng = np.random.default_rng(seed)
    base = rng.normal(0, 0.4, size=(24, 3))
    wobble = np.sin(np.linspace(0, 3, t))[:, None, None] * rng.normal(0, 0.5, size=(24, 3))
    rot = Rotation.from_rotvec((base + wobble).reshape(-1, 3)).as_matrix().reshape(t, 24, 3, 3)
    trans = np.c_[np.linspace(0, 1, t), np.full(t, 0.9), np.zeros(t)]
    return Motion(rot, trans, fps=60.0)


def test_surface_points_move_rigidly_with_their_segment():
    pool = SitePool(all_surface_sites()[::7])
    m = _motion()
    glob, joints, mounts = BODY.kinematics(
        torch.from_numpy(m.rotations).double(), torch.from_numpy(m.translation).double(), pool
    )
    rest = BODY.rest_joints()[list(pool.joints)] + BODY.site_offsets(pool)
    rest_d = np.linalg.norm(rest[:, None] - rest[None], axis=-1)
    for j in (0, 45, 89):  # distances between points of one segment are kept
        same = np.array(pool.joints)[:, None] == np.array(pool.joints)[None]
        d = np.linalg.norm(mounts[j].numpy()[:, None] - mounts[j].numpy()[None], axis=-1)
        np.testing.assert_allclose(d[same], rest_d[same], atol=1e-9)


def test_a_dorsal_forearm_sensor_reads_its_own_point_and_faces_out_of_the_skin():
    site = surface_site("left_forearm", "distal", "dorsal")
    pool = SitePool([site])
    m = _motion(120, seed=3)
    imu = synthesize(m, BODY, pool)
    rot = torch.from_numpy(m.rotations).double()
    glob, joints = BODY.forward_kinematics(rot, torch.from_numpy(m.translation).double())
    offset = torch.as_tensor(BODY.site_offsets(pool)[0])
    point = joints[:, site.joint] + glob[:, site.joint] @ offset  # its own trajectory
    expected = finite_difference_acceleration(point, 60.0).numpy()
    np.testing.assert_allclose(imu.acceleration[:, 0], expected, atol=1e-3)
    # the sensor's z axis points out of the skin: along the segment's rotated radial direction
    bone, _ = _axis_and_radius(site)
    axis = bone / np.linalg.norm(bone)
    radial = offset.numpy() - (offset.numpy() @ axis) * axis
    out = glob[:, site.joint].numpy() @ (radial / np.linalg.norm(radial))
    np.testing.assert_allclose(imu.orientation[:, 0, :, 2], out, atol=1e-5)
    np.testing.assert_allclose(imu.orientation[:, 0, :, 0], glob[:, site.joint].numpy() @ axis,
                               atol=1e-5)  # fmt: skip


def test_sampled_pools_are_symmetric_cover_every_zone_and_are_named_readably():
    for n in (24, 100, 400):
        pool = surface_pool(n)
        assert len(pool) == n
        names = set(pool.names)
        assert all(mirror_name(x) in names for x in names)
        zones = zone_members(pool)
        for zone in ZONES:
            assert any(label.endswith(zone) for label in zones), (n, zone)
    assert pool_from_spec("surface:100") == surface_pool(100)
    assert len(pool_from_spec("surface")) == 480 and len(pool_from_spec("joints")) == 24
    name = surface_site("left_forearm", "distal", "dorsal").name
    assert name == "left_forearm:distal:dorsal" and set(LEVELS) >= {"proximal", "distal"}
    with pytest.raises(InputError, match="surface:N"):
        pool_from_spec("surface:lots")
    with pytest.raises(InputError, match="sides"):
        surface_site("left_forearm", "distal", "lateral")


def test_zone_constraints_mean_only_these_zones_and_one_per_zone():
    pool = surface_pool(100)
    d = zone_constraints(pool, ["wrist", "head"])
    c = Constraints.from_dict(d)
    allowed = set(pool.names) - c.forbidden
    members = zone_members(pool)
    assert allowed == set(members["left_wrist"]) | set(members["right_wrist"]) | set(
        members["head"]
    )
    assert {g.name for g in c.groups} == {"left_wrist", "right_wrist", "head"}
    assert all(g.max == 1 for g in c.groups)
    with pytest.raises(InputError, match="unknown zone"):
        zone_constraints(pool, ["wristband"])
    joints = zone_members(pool_from_spec("joints"))  # the 24-joint pool has zones too
    assert joints["left_wrist"] == ["left_wrist"] and "head" in joints["head"]


@pytest.fixture(scope="module")
def surface_workbench():
    return prepare(
        {"params": {"n_subjects": 4, "trials": 1, "duration": 2.0,
                    "activities": ["walk", "waving"], "pool": "surface:40"},
         "window": 32, "stride": 32},
        {"network": {"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
         "train": {"epochs": 1, "batch_size": 16}},
        compute={"cache_dir": "", "progress": False},
    )  # fmt: skip


@pytest.mark.parametrize("name", sorted(SEARCHES))
def test_zones_are_honoured_by_every_strategy(name, surface_workbench):
    zones = ["wrist", "pocket", "head", "shoe"]
    sel = select_sensors(
        4, {"name": name, "params": SEARCHES[name]}, workbench=surface_workbench,
        problem={"zones": zones, "references": ()},
    )  # fmt: skip
    members = zone_members(surface_workbench.scorer.pool)
    wanted = {label for label in members if any(label.endswith(z) for z in zones)}
    for site in sel.sites:
        assert any(site in members[label] for label in wanted), (name, site)
    for label in wanted:
        assert sum(s in members[label] for s in sel.sites) <= 1, (name, label, sel.sites)


def test_the_zone_command_prints_surface_sites_and_writes_a_heat_map(tmp_path, capsys):
    rc = main(
        ["select", "--k", "6", "--pool", "surface:100", "--zones", "wrist,pocket,head,shoe",
         "--strategy", "backward", "--out", str(tmp_path), "--cache-dir", "", "--quiet",
         "--set", "data.params={n_subjects = 4, trials = 1, duration = 2.0, "
         "activities = ['walk', 'waving']}",
         "--set", "surrogate.train=" + '{"epochs": 1}',
         "--set", "surrogate.network=" + '{"d_model": 16, "layers": 1, "heads": 2, "ff": 32}']
    )  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    chosen = out.split("chosen sites:")[1].splitlines()[0].split(", ")
    assert len(chosen) == 6 and all(s.count(":") == 2 for s in chosen)
    png = (tmp_path / "selection-backward-transformer-k6-seed0-heatmap.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert main(["select", "--pool", "surface:many", "--out", str(tmp_path)]) == 2
    assert "surface:N" in capsys.readouterr().err


def test_surface_sites_need_a_body_with_surfaces():
    from placement.body.base import BodyModel

    class Bare(BodyModel):
        fingerprint = "bare"

        def kinematics(self, rotations, translation, sites):
            raise NotImplementedError

    with pytest.raises(InputError, match="surface sites"):
        Bare().mount_rotations(SitePool([surface_site("head", "mid", "anterior")]))


def test_exhaustive_refuses_a_wide_surface_pool_and_zones_make_it_affordable(surface_workbench):
    with pytest.raises(InputError, match="max_candidates"):
        select_sensors(6, "exhaustive", workbench=surface_workbench, problem={"references": ()})
    sel = select_sensors(
        4, "exhaustive", workbench=surface_workbench,
        problem={"references": (), "zones": ["wrist", "head", "shoe"]},
    )  # fmt: skip
    assert len(sel.sites) == 4
