"""
A parametric hand: ``fingers`` fingers evenly around a round palm, ``joints`` revolute joints each.

Base frame: the palm's centre, fingers rising along +z from a circle of ``palm_radius``. Finger k
stands at azimuth 2 pi k / fingers; its first joint turns about its own z (spread), the others
bend it towards the palm's axis (about its y; positive values close the hand). The phalanges share
``finger_length`` equally; their collision shapes are capsules (a cylinder and a sphere at each
end), the palm is a cylinder, and each finger ends in a tip link ``finger_<k>_tip`` whose origin
is the centre of its pad sphere (``FingerSpec(name, 'finger_<k>_tip', (0, 0, 0), tip_radius)``).
Lengths in metres. ``python -m formclosure_core.hand.parametric > examples/hands/three_finger.urdf``
writes the bundled three-finger hand (the defaults).
"""

import math


def parametric_hand_urdf(fingers=3, joints=3, palm_radius=0.04, finger_length=0.09,
                         link_radius=0.008, tip_radius=0.01, spread=0.5,
                         flexion=(-0.3, 1.6)):
    """Return the URDF text of the hand (see the module docstring); ValueError for bad sizes."""
    if fingers < 1 or joints < 2:
        raise ValueError('a parametric hand needs at least 1 finger and 2 joints a finger')
    if min(palm_radius, finger_length, link_radius, tip_radius) <= 0:
        raise ValueError('the parametric hand\'s sizes must be positive')
    phalanx = finger_length / (joints - 1)
    parts = [f'<robot name="parametric_hand_{fingers}x{joints}">',
             '  <!-- written by formclosure_core.hand.parametric.parametric_hand_urdf -->',
             '  <link name="palm">',
             _collision(f'<cylinder radius="{palm_radius + link_radius:.6g}" length="0.02"/>',
                        '0 0 -0.01'),
             '  </link>']
    for k in range(fingers):
        azimuth = 2 * math.pi * k / fingers
        x, y = palm_radius * math.cos(azimuth), palm_radius * math.sin(azimuth)
        parent = 'palm'
        for i in range(joints):
            link = f'finger_{k}_link_{i}'
            if i == 0:  # x axis towards the palm's axis, so bending about +y closes the finger
                origin = f'xyz="{x:.9g} {y:.9g} 0" rpy="0 0 {azimuth + math.pi:.9g}"'
                axis, limits = '0 0 1', (-spread, spread)
            else:
                origin = f'xyz="0 0 {0 if i == 1 else phalanx:.9g}" rpy="0 0 0"'
                axis, limits = '0 1 0', flexion
            parts += [f'  <joint name="finger_{k}_joint_{i}" type="revolute">',
                      f'    <parent link="{parent}"/><child link="{link}"/>',
                      f'    <origin {origin}/><axis xyz="{axis}"/>',
                      f'    <limit lower="{limits[0]:.9g}" upper="{limits[1]:.9g}" '
                      f'effort="1" velocity="1"/>',
                      '  </joint>',
                      f'  <link name="{link}">']
            if i > 0:  # a capsule along the phalanx: cylinder and two end spheres
                parts += [_collision(f'<cylinder radius="{link_radius:.6g}" '
                                     f'length="{phalanx:.9g}"/>', f'0 0 {phalanx / 2:.9g}'),
                          _collision(f'<sphere radius="{link_radius:.6g}"/>', '0 0 0'),
                          _collision(f'<sphere radius="{link_radius:.6g}"/>',
                                     f'0 0 {phalanx:.9g}')]
            parts.append('  </link>')
            parent = link
        parts += [f'  <joint name="finger_{k}_tip_joint" type="fixed">',
                  f'    <parent link="{parent}"/><child link="finger_{k}_tip"/>',
                  f'    <origin xyz="0 0 {phalanx:.9g}" rpy="0 0 0"/>',
                  '  </joint>',
                  f'  <link name="finger_{k}_tip">',
                  _collision(f'<sphere radius="{tip_radius:.6g}"/>', '0 0 0'),
                  '  </link>']
    parts.append('</robot>')
    return '\n'.join(parts) + '\n'


def _collision(geometry, xyz):
    return (f'    <collision><origin xyz="{xyz}" rpy="0 0 0"/>'
            f'<geometry>{geometry}</geometry></collision>')


def parametric_fingers(fingers=3, tip_radius=0.01):
    """Return the FingerSpecs of a parametric hand, named ``finger_<k>``."""
    from formclosure_core.hand.fingers import FingerSpec
    return {f'finger_{k}': FingerSpec(f'finger_{k}', f'finger_{k}_tip', (0.0, 0.0, 0.0),
                                      tip_radius) for k in range(fingers)}


if __name__ == '__main__':
    print(parametric_hand_urdf(), end='')
