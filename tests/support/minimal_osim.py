"""A small hand-written OpenSim 4 model of a thumb (not taken from any model file) for reader tests.

The chain trapezium -> firstmc1 -> firstmc -> proximal_thumb -> distal_thumb with simple axes, an
FPL-like and an APL-like muscle and one wrap cylinder. ``make_osim(**edits)`` returns the XML
text; edits replace named fragments so tests can break one thing at a time.
"""

from __future__ import annotations

JOINT = """
<CustomJoint name="{name}">
  <socket_parent_frame>{parent}_offset</socket_parent_frame>
  <socket_child_frame>{child}_offset</socket_child_frame>
  <coordinates><Coordinate name="{coord}"><default_value>0</default_value><range>-1 1</range></Coordinate></coordinates>
  <frames>
    <PhysicalOffsetFrame name="{parent}_offset"><socket_parent>/bodyset/{parent}</socket_parent>
      <translation>{offset}</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
    <PhysicalOffsetFrame name="{child}_offset"><socket_parent>/bodyset/{child}</socket_parent>
      <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
  </frames>
  <SpatialTransform>
    <TransformAxis name="rotation1"><coordinates>{coord}</coordinates><axis>{axis}</axis>{function}</TransformAxis>
    <TransformAxis name="rotation2"><axis>0 1 0</axis><Constant name="function"><value>0</value></Constant></TransformAxis>
    <TransformAxis name="rotation3"><axis>0 0 1</axis><Constant name="function"><value>0</value></Constant></TransformAxis>
    <TransformAxis name="translation1"><axis>1 0 0</axis><Constant name="function"><value>0</value></Constant></TransformAxis>
    <TransformAxis name="translation2"><axis>0 1 0</axis><Constant name="function"><value>0</value></Constant></TransformAxis>
    <TransformAxis name="translation3"><axis>0 0 1</axis><Constant name="function"><value>0</value></Constant></TransformAxis>
  </SpatialTransform>
</CustomJoint>"""

LINEAR = '<LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction>'

TEMPLATE = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="mini_thumb">
  <Ground name="ground"/>
  <BodySet><objects>
    <Body name="radius"/>
    <Body name="trapezium"/>
    <Body name="firstmc1"/>
    <Body name="firstmc">
      <WrapObjectSet><objects>
        {wrap}
      </objects></WrapObjectSet>
    </Body>
    <Body name="proximal_thumb"/>
    {distal_body}
  </objects></BodySet>
  <JointSet><objects>
    <WeldJoint name="ground_radius"><socket_parent_frame>ground_offset</socket_parent_frame>
      <socket_child_frame>radius_offset</socket_child_frame>
      <frames><PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      <PhysicalOffsetFrame name="radius_offset"><socket_parent>/bodyset/radius</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame></frames>
    </WeldJoint>
    <WeldJoint name="radius_trapezium"><socket_parent_frame>radius_offset</socket_parent_frame>
      <socket_child_frame>trapezium_offset</socket_child_frame>
      <frames><PhysicalOffsetFrame name="radius_offset"><socket_parent>/bodyset/radius</socket_parent><translation>0 -0.05 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      <PhysicalOffsetFrame name="trapezium_offset"><socket_parent>/bodyset/trapezium</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame></frames>
    </WeldJoint>
    {joints}
  </objects></JointSet>
  <ForceSet><objects>
    <Millard2012EquilibriumMuscle name="FPL">
      <GeometryPath name="path"><PathPointSet><objects>
        <PathPoint name="p1"><socket_parent_frame>/bodyset/radius</socket_parent_frame><location>0.01 0.0 0.0</location></PathPoint>
        <PathPoint name="p2"><socket_parent_frame>/bodyset/firstmc</socket_parent_frame><location>0.01 -0.02 0.0</location></PathPoint>
        <PathPoint name="p3"><socket_parent_frame>/bodyset/proximal_thumb</socket_parent_frame><location>0.008 -0.02 0.0</location></PathPoint>
        {fpl_last_point}
      </objects></PathPointSet>
      <PathWrapSet><objects><PathWrap name="pw"><wrap_object>{wrap_ref}</wrap_object><range>-1 -1</range></PathWrap></objects></PathWrapSet>
      </GeometryPath>
      <max_isometric_force>100</max_isometric_force>
    </Millard2012EquilibriumMuscle>
    <Millard2012EquilibriumMuscle name="APL">
      <GeometryPath name="path"><PathPointSet><objects>
        <PathPoint name="a1"><socket_parent_frame>/bodyset/radius</socket_parent_frame><location>0.0 0.0 -0.01</location></PathPoint>
        <PathPoint name="a2"><socket_parent_frame>/bodyset/firstmc</socket_parent_frame><location>0.0 -0.005 -0.008</location></PathPoint>
      </objects></PathPointSet></GeometryPath>
      <max_isometric_force>50</max_isometric_force>
    </Millard2012EquilibriumMuscle>
  </objects></ForceSet>
</Model>
</OpenSimDocument>
"""

# flexion about -z moves +y-pointing bones toward +x... the axes are chosen so that FPL (palmar, +x side)
# flexes with +q and APL (on -z side) abducts with +q.
CHAIN = [
    ("CMC1a", "trapezium", "firstmc1", "cmc_flexion", "0 0 0", "0 0 -1"),
    ("CMC1b", "firstmc1", "firstmc", "cmc_abduction", "0 0 0", "1 0 0"),
    ("MCP", "firstmc", "proximal_thumb", "mp_flexion", "0 -0.04 0", "0 0 -1"),
    ("IP", "proximal_thumb", "distal_thumb", "ip_flexion", "0 -0.03 0", "0 0 -1"),
]

DEFAULT_WRAP = """<WrapCylinder name="MPcyl"><active>true</active><xyz_body_rotation>0 0 0</xyz_body_rotation>
  <translation>0 -0.04 0</translation><quadrant>+x</quadrant><radius>0.006</radius><length>0.02</length></WrapCylinder>"""


def make_osim(
    *,
    function: str = LINEAR,
    wrap: str = DEFAULT_WRAP,
    wrap_ref: str = "MPcyl",
    distal_body: str = '<Body name="distal_thumb"/>',
    drop_joint: str | None = None,
    fpl_last_point: str | None = None,
) -> str:
    joints = "".join(
        JOINT.format(name=n, parent=p, child=c, coord=q, offset=o, axis=a, function=function)
        for n, p, c, q, o, a in CHAIN
        if n != drop_joint
    )
    if fpl_last_point is None:
        fpl_last_point = (
            '<PathPoint name="p4"><socket_parent_frame>/bodyset/distal_thumb</socket_parent_frame>'
            "<location>0.006 -0.015 0.0</location></PathPoint>"
        )
    return TEMPLATE.format(
        joints=joints, wrap=wrap, wrap_ref=wrap_ref, distal_body=distal_body, fpl_last_point=fpl_last_point
    )
