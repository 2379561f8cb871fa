"""The public place: the MJCF model and the four layouts (DESIGN.md section 5; FACTS.md, MuJoCo).

One model serves every scene. Floor and ceiling are thin boxes, not planes, and curved geoms have few
slices: on the software renderer planes cost about 10 ms a frame, boxes almost nothing. Walls and
furniture are a fixed pool of box geoms that each episode moves, resizes and shades in place (about
0.3 ms, against about 1 ms for recompiling). People are kinematic mocap bodies whose limbs hang on
hinge joints set directly in qpos: nothing is ever physically stepped.
The robot stands at the origin facing +x; world z is up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdarqn_cli.config_sim import SimConfig

N_WALLS = 4
N_FURNITURE = 16
#: Nominal person height (top of the head) at scale 1; a person of height h is the template scaled by h/1.72.
PERSON_HEIGHT = 1.72
#: MuJoCo geom group of people's arms and of the parts that show which way they face (chest, nose, feet): drawn
#: like the rest (groups 0-2 are visible by default), and left out of the ceiling observer's segmentation pass so
#: that they neither hide their own torso nor count as one (the torso's silhouette there is the box's, as the
#: oracle's in-view test assumes).
ARM_GROUP = 1
#: Where unused geoms and absent people wait: below the floor and beyond the far clipping plane.
HIDDEN_Z = -200.0


def _person_xml(i: int) -> str:
    """One person: torso box (wider than deep, so orientation shows), head with hair at the back,
    hinged legs (gait) and arms (shoulder flexion + abduction, elbow flexion).

    The front shows in both modalities, also where the crop holds only the torso (a person within about
    1.5 m): a rounded chest stands 4 cm proud of the flat back, a nose 3.5 cm proud of the face, feet
    point forward, and relaxed arms hang with the elbows bent forward (`people._REST_POSE`), so that the
    hands are about 0.2 m nearer the camera than the torso when someone faces it and behind it when they
    turn away. Before, the torso was a box symmetric front to back and the oracle's "facing" read a
    heading the depth image could not show (README "A visible front")."""
    p = f"p{i}"
    arms = []
    for side, y, abd in (("r", -0.235, "-1 0 0"), ("l", 0.235, "1 0 0")):
        arms.append(f"""
      <body name="{p}_{side}ua" pos="0 {y} 1.44">
        <joint name="{p}_{side}sf" axis="0 -1 0"/><joint name="{p}_{side}sa" axis="{abd}"/>
        <geom name="{p}_{side}ua" type="capsule" fromto="0 0 0 0 0 -0.29" size="0.045" material="{p}_shirt"
              group="{ARM_GROUP}"/>
        <body name="{p}_{side}fa" pos="0 0 -0.29">
          <joint name="{p}_{side}e" axis="0 -1 0"/>
          <geom name="{p}_{side}fa" type="capsule" fromto="0 0 0 0 0 -0.25" size="0.04" material="{p}_skin"
                group="{ARM_GROUP}"/>
          <geom name="{p}_{side}hand" type="sphere" pos="0 0 -0.28" size="0.05" material="{p}_skin"
                group="{ARM_GROUP}"/>
        </body>
      </body>""")
    legs = []
    for side, y in (("r", -0.09), ("l", 0.09)):
        legs.append(f"""
      <body name="{p}_{side}leg" pos="0 {y} 0.88">
        <joint name="{p}_{side}hip" axis="0 -1 0"/>
        <geom name="{p}_{side}leg" type="capsule" fromto="0 0 0 0 0 -0.81" size="0.065" material="{p}_legs"/>
        <geom name="{p}_{side}foot" type="box" pos="0.07 0 -0.855" size="0.115 0.045 0.025" material="{p}_legs"
              group="{ARM_GROUP}"/>
      </body>""")
    return f"""
    <body name="{p}" mocap="true" pos="0 0 {HIDDEN_Z}">
      <geom name="{p}_torso" type="box" pos="0 0 1.21" size="0.11 0.19 0.26" material="{p}_shirt"/>
      <geom name="{p}_chest" type="capsule" fromto="0.06 -0.11 1.33 0.06 0.11 1.33" size="0.09"
            material="{p}_shirt" group="{ARM_GROUP}"/>
      <geom name="{p}_hips" type="box" pos="0 0 0.92" size="0.10 0.16 0.07" material="{p}_legs"/>
      <geom name="{p}_head" type="sphere" pos="0.01 0 1.615" size="0.10" material="{p}_skin"/>
      <geom name="{p}_hair" type="sphere" pos="-0.035 0 1.645" size="0.093" material="{p}_hair"/>
      <geom name="{p}_nose" type="box" pos="0.115 0 1.60" size="0.03 0.017 0.028" material="{p}_skin"
            group="{ARM_GROUP}"/>
      {''.join(legs)}{''.join(arms)}
    </body>"""


def _robot_xml(cfg: SimConfig) -> str:
    """A Pepper-like robot: body yaw, head pitch, a head camera at camera_height_m, a touch site in the
    right hand (DESIGN.md section 5)."""
    head_z = cfg.camera_height_m - 0.08
    arms = []
    for side, y, roll in (("r", -0.2, "-1 0 0"), ("l", 0.2, "1 0 0")):
        site = ('<site name="r_hand_touch" pos="0 0 -0.24" size="0.045" group="5"/>' if side == "r" else "")
        arms.append(f"""
      <body name="robot_{side}arm" pos="0 {y} 0.86">
        <joint name="{side}_shoulder_pitch" axis="0 -1 0"/><joint name="{side}_shoulder_roll" axis="{roll}"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.045" material="robot"/>
        <body name="robot_{side}forearm" pos="0 0 -0.2">
          <joint name="{side}_elbow" axis="0 -1 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.04" material="robot"/>
          {site}
        </body>
      </body>""")
    return f"""
    <body name="robot" pos="0 0 0">
      <joint name="body_yaw" axis="0 0 1"/>
      <geom type="cylinder" pos="0 0 0.12" size="0.24 0.12" material="robot"/>
      <geom type="capsule" fromto="0 0 0.25 0 0 0.9" size="0.15" material="robot"/>
      <body name="robot_head" pos="0 0 {head_z:.3f}">
        <joint name="head_pitch" axis="0 -1 0"/>
        <geom type="sphere" size="0.12" material="robot"/>
        <camera name="head" pos="0.13 0 0.08" xyaxes="0 -1 0 0 0 1" fovy="{cfg.fovy_deg}"/>
      </body>
      {''.join(arms)}
    </body>"""


def build_xml(cfg: SimConfig) -> str:
    """The whole MJCF: floor, ceiling, the geom pool, the robot and six person slots."""
    materials = ['<material name="robot" rgba="0.92 0.92 0.92 1"/>',
                 '<material name="floor" rgba="0.45 0.45 0.45 1"/>',
                 '<material name="ceiling" rgba="0.8 0.8 0.8 1"/>']
    for i in range(6):
        for part in ("shirt", "legs", "skin", "hair"):
            materials.append(f'<material name="p{i}_{part}" rgba="0.5 0.5 0.5 1"/>')
    pool = [f'<geom name="wall{i}" type="box" pos="0 0 {HIDDEN_Z}" size="0.1 0.1 0.1" rgba="0.7 0.7 0.7 1"/>'
            for i in range(N_WALLS)]
    pool += [f'<geom name="furn{i}" type="box" pos="0 0 {HIDDEN_Z}" size="0.1 0.1 0.1" rgba="0.5 0.5 0.5 1"/>'
             for i in range(N_FURNITURE)]
    people = "".join(_person_xml(i) for i in range(6))
    return f"""<mujoco model="social_interaction">
  <compiler angle="radian"/>
  <statistic extent="10" center="0 0 1"/>
  <visual>
    <global offwidth="320" offheight="240" fovy="{cfg.fovy_deg}"/>
    <quality offsamples="0" shadowsize="0" numslices="14" numstacks="7" numquads="1"/>
    <map znear="0.01" zfar="5"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>
  <asset>{''.join(materials)}</asset>
  <worldbody>
    <light name="ceiling_light" directional="true" pos="2 0 3" dir="0.3 0.2 -1" castshadow="false"
           diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <geom name="floor" type="box" pos="0 0 -0.01" size="30 30 0.01" material="floor"/>
    <geom name="ceiling" type="box" pos="0 0 3.01" size="30 30 0.01" material="ceiling"/>
    {''.join(pool)}
    {_robot_xml(cfg)}
    {people}
  </worldbody>
  <sensor><touch name="r_hand_touch" site="r_hand_touch"/></sensor>
</mujoco>"""


@dataclass(frozen=True)
class Box:
    """An axis-aligned box on the floor: centre (x, y), half sizes (hx, hy, hz), grey shade."""

    x: float
    y: float
    hx: float
    hy: float
    hz: float
    shade: float


@dataclass(frozen=True)
class Layout:
    """A drawn scene: walkable bounds (x0, x1, y0, y1), obstacles for the social force, entry points."""

    name: str
    bounds: tuple[float, float, float, float]
    walls: tuple[Box, ...]
    furniture: tuple[Box, ...]
    ceiling_height: float
    light: float

    def entry_points(self) -> list[tuple[float, float]]:
        """Where people enter and leave: the side edges (and the far edge of open rooms)."""
        x0, x1, y0, y1 = self.bounds
        pts = [(x, y) for x in np.linspace(max(x0, 1.5), x1 - 0.5, 4) for y in (y0 + 0.3, y1 - 0.3)]
        if self.name != "corridor":
            pts += [(x1 - 0.4, y) for y in np.linspace(y0 + 1.0, y1 - 1.0, 3)]
        return pts


def _walls(x0: float, x1: float, y0: float, y1: float, h: float, shade: float) -> list[Box]:
    t = 0.1
    return [Box((x0 + x1) / 2, y0 - t, (x1 - x0) / 2 + t, t, h / 2, shade),
            Box((x0 + x1) / 2, y1 + t, (x1 - x0) / 2 + t, t, h / 2, shade),
            Box(x1 + t, (y0 + y1) / 2, t, (y1 - y0) / 2 + t, h / 2, shade * 0.92),
            Box(x0 - t, (y0 + y1) / 2, t, (y1 - y0) / 2 + t, h / 2, shade * 0.92)]


def draw_layout(name: str, rng: np.random.Generator) -> Layout:
    """Draw one scene of a named layout, jittering sizes, places and shades."""
    j = lambda s: float(rng.uniform(-s, s))  # noqa: E731
    shade = float(rng.uniform(0.55, 0.85))
    furn: list[Box] = []
    if name == "cafeteria":
        x1, y0, y1 = 8.0 + j(1.0), -5.0 + j(0.5), 5.0 + j(0.5)
        for tx in (3.2, 5.4):
            for ty in (-2.6, 2.6, 0.0):
                if ty == 0.0 and tx < 4.0:
                    continue
                cx, cy = tx + j(0.3), ty + j(0.3)
                furn.append(Box(cx, cy, 0.45, 0.45, 0.37, float(rng.uniform(0.3, 0.8))))
                furn.append(Box(cx, cy - 0.75, 0.2, 0.2, 0.23, float(rng.uniform(0.2, 0.6))))
                furn.append(Box(cx, cy + 0.75, 0.2, 0.2, 0.23, float(rng.uniform(0.2, 0.6))))
        furn.append(Box(x1 - 0.4, 0.0 + j(1.0), 0.35, 1.5, 0.55, float(rng.uniform(0.3, 0.7))))  # counter
    elif name == "common_room":
        x1, y0, y1 = 6.5 + j(0.7), -4.0 + j(0.4), 4.0 + j(0.4)
        furn.append(Box(3.0 + j(0.4), y0 + 0.5, 1.0, 0.4, 0.4, float(rng.uniform(0.15, 0.5))))  # sofa
        furn.append(Box(3.6 + j(0.4), y1 - 0.5, 1.0, 0.4, 0.4, float(rng.uniform(0.15, 0.5))))  # sofa
        furn.append(Box(3.3 + j(0.4), j(0.8), 0.5, 0.35, 0.22, float(rng.uniform(0.4, 0.8))))  # low table
        furn.append(Box(x1 - 0.25, -1.8 + j(0.5), 0.25, 0.9, 0.9, float(rng.uniform(0.2, 0.6))))  # shelf
        furn.append(Box(x1 - 0.25, 1.8 + j(0.5), 0.25, 0.9, 0.9, float(rng.uniform(0.2, 0.6))))  # shelf
        furn.append(Box(1.6 + j(0.2), y1 - 0.35, 0.3, 0.3, 0.6, float(rng.uniform(0.3, 0.7))))  # plant
    elif name == "entrance":
        x1, y0, y1 = 9.0 + j(1.0), -3.5 + j(0.3), 3.5 + j(0.3)
        furn.append(Box(4.5 + j(0.5), y0 + 0.6, 0.9, 0.35, 0.55, float(rng.uniform(0.3, 0.7))))  # desk
        for py in (-1.6, 1.6):
            furn.append(Box(6.0 + j(0.4), py + j(0.2), 0.25, 0.25, 1.5, shade * 0.9))  # pillars
        furn.append(Box(x1 - 0.1, -2.0, 0.1, 0.9, 1.5, shade * 0.8))  # door frame left
        furn.append(Box(x1 - 0.1, 2.0, 0.1, 0.9, 1.5, shade * 0.8))  # door frame right
        furn.append(Box(2.0 + j(0.3), y1 - 0.3, 0.5, 0.2, 0.6, float(rng.uniform(0.2, 0.6))))  # notice board
    elif name == "corridor":
        x1, y0, y1 = 3.8 + j(0.4), -8.0, 8.0
        for k in range(4):
            furn.append(Box(x1 - 0.12, -6.0 + 4.0 * k + j(0.5), 0.12, 0.45, 1.05, shade * 0.6))  # doors
        furn.append(Box(x1 - 0.25, j(2.0), 0.25, 0.6, 0.45, float(rng.uniform(0.2, 0.6))))  # bench
    else:
        raise ValueError(f"unknown layout {name!r}")
    x0 = -0.8
    height = 2.8 + j(0.3)
    return Layout(name=name, bounds=(x0, x1, y0, y1), walls=tuple(_walls(x0, x1, y0, y1, height, shade)),
                  furniture=tuple(furn), ceiling_height=height, light=float(rng.uniform(0.35, 0.65)))


class ScenePool:
    """Writes a drawn layout into the model's geom pool (pos, size, rgba edited in place)."""

    def __init__(self, model) -> None:  # noqa: ANN001 (mujoco.MjModel)
        import mujoco

        self.model = model
        gid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        self.walls = [gid(f"wall{i}") for i in range(N_WALLS)]
        self.furniture = [gid(f"furn{i}") for i in range(N_FURNITURE)]
        self.ceiling = gid("ceiling")
        self.floor_mat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, "floor")
        self.light = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "ceiling_light")

    def apply(self, layout: Layout, rng: np.random.Generator) -> None:
        """Move the pool's boxes to the layout; unused ones go below the floor."""
        m = self.model
        for ids, boxes in ((self.walls, layout.walls), (self.furniture, layout.furniture)):
            for k, g in enumerate(ids):
                if k < len(boxes):
                    b = boxes[k]
                    m.geom_pos[g] = (b.x, b.y, b.hz)
                    m.geom_size[g] = (b.hx, b.hy, b.hz)
                    m.geom_rgba[g] = (b.shade, b.shade, b.shade, 1.0)
                else:
                    m.geom_pos[g] = (0.0, 0.0, HIDDEN_Z)
        m.geom_pos[self.ceiling] = (0.0, 0.0, layout.ceiling_height + 0.01)
        floor = float(rng.uniform(0.3, 0.55))
        m.mat_rgba[self.floor_mat] = (floor, floor, floor, 1.0)
        m.light_diffuse[self.light] = (layout.light,) * 3
