"""Boundary mesh and MJCF -> mesh conversion (pure geometry, property-based)."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from app.server.boundary_mesh import boundary_mesh, orthonormal_basis  # noqa: E402
from app.server.mjcf_to_viser import model_to_meshes, quat_wxyz_to_matrix  # noqa: E402

unit = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    s=st.floats(0.01, 0.07),
    h=st.floats(0.001, 0.15),
    theta=st.floats(5.0, 85.0),
    ax=st.tuples(unit, unit, unit).filter(lambda v: np.linalg.norm(v) > 0.1),
    p=st.tuples(unit, unit, unit),
)
def test_boundary_vertices_lie_on_the_spec_surfaces(s, h, theta, ax, p):
    """Every vertex is on the bottom disc (h=0, r<=S), the funnel wall at its top
    (r = S + H/tan(theta), h=H) or the upper plane ring (h=H, r>=that)."""
    m = boundary_mesh(
        target_world_m=p,
        approach_axis_world=ax,
        bottom_radius_m=s,
        height_m=h,
        wall_angle_deg=theta,
    )
    _, _, a = orthonormal_basis(np.asarray(ax))
    rel = m.vertices_world_m.astype(float) - np.asarray(p)
    hh = rel @ a
    rr = np.linalg.norm(rel - np.outer(hh, a), axis=1)
    r_top = s + h / math.tan(math.radians(theta))
    tol = 1e-5 + 1e-6 * max(1.0, float(np.abs(p).max()))
    on_bottom = (np.abs(hh) < tol) & (rr <= s + tol)
    on_top = (np.abs(hh - h) < tol) & (rr >= r_top - 1e-4)
    assert np.all(on_bottom | on_top)
    # the wall's vertices satisfy r = S + h / tan(theta) at both of its ends
    assert np.any(np.abs(rr - s) < 1e-4) and np.any(np.abs(rr - r_top) < 1e-4)
    assert m.faces.max() < len(m.vertices_world_m) and m.faces.shape[1] == 3


def test_boundary_off_when_height_zero_and_bad_input_raises():
    kw = dict(target_world_m=(0, 0, 0), approach_axis_world=(0, 0, 1))
    assert boundary_mesh(**kw, bottom_radius_m=0.03, height_m=0.0, wall_angle_deg=30) is None
    with pytest.raises(ValueError, match="wall_angle_deg"):
        boundary_mesh(**kw, bottom_radius_m=0.03, height_m=0.05, wall_angle_deg=90)
    with pytest.raises(ValueError, match="approach axis"):
        boundary_mesh(
            target_world_m=(0, 0, 0),
            approach_axis_world=(0, 0, 0),
            bottom_radius_m=0.03,
            height_m=0.05,
            wall_angle_deg=30,
        )


def test_tighter_parameters_give_a_narrower_funnel_top():
    def top_radius(**kw):
        m = boundary_mesh(target_world_m=(0, 0, 0), approach_axis_world=(0, 0, 1), **kw)
        v = m.vertices_world_m
        wall_top = v[np.abs(v[:, 2] - kw["height_m"]) < 1e-6]
        return float(np.linalg.norm(wall_top[:, :2], axis=1).min())

    loose = top_radius(bottom_radius_m=0.05, height_m=0.05, wall_angle_deg=30)
    tight = top_radius(bottom_radius_m=0.03, height_m=0.05, wall_angle_deg=60)
    assert tight < loose
    assert loose == pytest.approx(0.05 + 0.05 / math.tan(math.radians(30)), rel=1e-5)


XML = """
<mujoco>
  <asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 2 0.1"/>
    <geom name="hidden" type="box" size=".1 .1 .1" group="3"/>
    <geom name="clear" type="sphere" size=".1" rgba="1 0 0 0"/>
    <body name="b" pos="0 0 1">
      <freejoint/>
      <geom name="box" type="box" size=".1 .2 .3" pos="0.5 0 0" euler="0 0 90"/>
      <geom name="cap" type="capsule" size=".05 .2"/>
      <geom name="cyl" type="cylinder" size=".05 .1" pos="0 0 -1"/>
      <geom name="ell" type="ellipsoid" size=".1 .2 .3"/>
      <geom name="tet" type="mesh" mesh="tet" rgba="0 1 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_model_to_meshes_bakes_geom_poses_and_skips_hidden():
    model = mujoco.MjModel.from_xml_string(XML)
    bodies = {b.name: b for b in model_to_meshes(model)}
    assert [g.name for g in bodies["world"].geoms] == ["floor"]  # hidden/clear skipped
    geoms = {g.name: g for g in bodies["b"].geoms}
    assert set(geoms) == {"box", "cap", "cyl", "ell", "tet"}
    box = geoms["box"].vertices_body_m
    # rotated 90 deg about z: x half-size 0.2, y half-size 0.1, centred at x = 0.5
    np.testing.assert_allclose(box.min(0), [0.3, -0.1, -0.3], atol=1e-6)
    np.testing.assert_allclose(box.max(0), [0.7, 0.1, 0.3], atol=1e-6)
    cap = geoms["cap"].vertices_body_m
    assert cap[:, 2].max() == pytest.approx(0.25, abs=1e-6)
    np.testing.assert_allclose(geoms["ell"].vertices_body_m.max(0), [0.1, 0.2, 0.3], atol=1e-3)
    assert geoms["cyl"].vertices_body_m[:, 2].min() == pytest.approx(-1.1, abs=1e-6)
    assert geoms["tet"].rgba == (0.0, 1.0, 0.0, 1.0)
    for g in geoms.values():
        assert g.faces.max() < len(g.vertices_body_m)


def test_mesh_faces_face_outward():
    """Closed primitives: the signed volume is positive (outward winding), so the
    default front-side rendering shows them."""
    model = mujoco.MjModel.from_xml_string(XML)
    geoms = {g.name: g for b in model_to_meshes(model) for g in b.geoms}
    for name in ("box", "cap", "cyl", "ell"):
        v, f = geoms[name].vertices_body_m.astype(float), geoms[name].faces
        c = v.mean(0)
        vol = np.einsum("ij,ij->i", v[f[:, 0]] - c, np.cross(v[f[:, 1]] - c, v[f[:, 2]] - c))
        assert vol.sum() > 0, name


@settings(max_examples=30, deadline=None)
@given(st.tuples(unit, unit, unit, unit).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_quaternion_matrix_matches_mujoco(q):
    q = np.asarray(q) / np.linalg.norm(q)
    ref = np.zeros(9)
    mujoco.mju_quat2Mat(ref, q)
    np.testing.assert_allclose(quat_wxyz_to_matrix(q), ref.reshape(3, 3), atol=1e-9)
