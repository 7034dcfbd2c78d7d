"""
Benchmark the hand wing's kinematics against Pinocchio (``pin``) on the bundled Allegro hand.

Compared, in one run, with the median of ``--repeats`` rounds (``time.perf_counter``; every round
runs each contender in turn, so both meet the same load from other processes):

- forward kinematics of the index finger's pad over ``--postures`` random postures (seed 0):
  ``Finger.pads`` (numpy, all postures in one call) against ``pinocchio.forwardKinematics`` +
  ``updateFramePlacement`` per posture (Pinocchio has no batched call; its loop runs in Python);
  yourdfpy's scene graph (the reference path) on a tenth of them, for scale;
- one IK solve (pad to the pad position of a random posture): ``HandModel.solve_ik`` (8 starts
  batched in numpy) against the same damped least squares written on Pinocchio's
  ``computeFrameJacobian`` (the same starts one after the other, stopping at the first reached);
- load time: ``HandModel.from_urdf`` against ``pinocchio.buildModelFromXML`` (+ ``createData``),
  and the import time of each library in a fresh interpreter;
- install size: the files of each library and the distributions it needs (importlib.metadata).

Both FK paths are checked to agree (largest difference printed). Pinocchio is not a dependency:
``pip install pin`` to run this. Prints each figure, the ratios, the load averages, then a
machine-readable ``RESULT`` line. Run from the project root:
``python benchmarks/hand_kinematics_bench.py [--postures N] [--repeats R]``.
"""

import argparse
import importlib.metadata
import os
from pathlib import Path
import re
import statistics
import subprocess
import sys
import time

import numpy as np

from formclosure_core.hand import FingerSpec, HandModel
from formclosure_core.hand.ik import REACHED, starts

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / 'examples' / 'hands' / 'allegro_right.urdf'
TIPS = {'index': 'link_3.0_tip', 'middle': 'link_7.0_tip', 'ring': 'link_11.0_tip',
        'thumb': 'link_15.0_tip'}
FINGER = 'index'
DLS_ITERATIONS = 150


def load_ours():
    return HandModel.from_urdf(URDF.read_text(), {n: FingerSpec(n, t, (0, 0, 0), 0.012)
                                                  for n, t in TIPS.items()})


def load_pin(pin):
    model = pin.buildModelFromXML(URDF.read_text())
    return model, model.createData()


def pin_q(model, hand, finger, q):
    """Return Pinocchio's configuration of a finger posture (the other joints at 0)."""
    full = np.zeros(model.nq)
    for name, value in zip(finger.joint_names, q):
        full[model.joints[model.getJointId(name)].idx_q] = value
    return full


def pin_fk(pin, model, data, frame, configurations):
    out = np.empty((len(configurations), 3))
    for i, qp in enumerate(configurations):
        pin.forwardKinematics(model, data, qp)
        out[i] = pin.updateFramePlacement(model, data, frame).translation
    return out


def pin_ik(pin, model, data, frame, finger, columns, target, first_starts):
    """Damped least squares as in ``ik`` on Pinocchio's Jacobian, start after start."""
    tolerance = REACHED * finger.length
    best = (np.inf, None)
    for start in first_starts:
        q = start.copy()
        for _ in range(DLS_ITERATIONS):
            qp = pin_q(model, None, finger, q)
            pin.forwardKinematics(model, data, qp)
            pad = pin.updateFramePlacement(model, data, frame).translation
            error = target - pad
            norm = np.linalg.norm(error)
            if norm <= 0.1 * tolerance:
                break
            jac = pin.computeFrameJacobian(model, data, qp, frame,
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3, columns]
            system = jac @ jac.T + ((0.5 * norm) ** 2 + (1e-6 * finger.length) ** 2) * np.eye(3)
            dq = jac.T @ np.linalg.solve(system, error)
            dq *= min(1.0, 0.4 / max(np.abs(dq).max(), 1e-300))
            q = np.clip(q + dq, finger.lower, finger.upper)
        if norm < best[0]:
            best = (norm, q)
        if norm <= tolerance:
            break
    return best


def median_time(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def import_time(module):
    code = f'import time; s = time.perf_counter(); import {module}; print(time.perf_counter() - s)'
    runs = [float(subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                                 check=True).stdout) for _ in range(3)]
    return statistics.median(runs)


def install_size(distribution, seen=None):
    """Return the bytes of a distribution's files and of every distribution it requires."""
    seen = set() if seen is None else seen
    key = re.sub(r'[-_.]+', '-', distribution).lower()
    if key in seen:
        return 0
    seen.add(key)
    try:
        dist = importlib.metadata.distribution(distribution)
    except importlib.metadata.PackageNotFoundError:
        return 0
    total = sum(os.path.getsize(f.locate()) for f in dist.files or () if Path(f.locate()).is_file())
    for requirement in dist.requires or ():
        if 'extra ==' in requirement:
            continue
        name = re.match(r'[A-Za-z0-9_.-]+', requirement).group(0)
        if name.lower() not in ('numpy', 'scipy'):  # both are ours anyway
            total += install_size(name, seen)
    return total


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--postures', type=int, default=10000)
    parser.add_argument('--repeats', type=int, default=7)
    args = parser.parse_args()
    try:
        import pinocchio as pin
    except ImportError:
        sys.exit('Pinocchio is not installed: pip install pin')
    import yourdfpy

    load = {}
    load['ours'] = median_time(load_ours, args.repeats)
    load['pin'] = median_time(lambda: load_pin(pin), args.repeats)
    hand = load_ours()
    model, data = load_pin(pin)
    finger = hand.fingers[FINGER]
    frame = model.getFrameId(finger.spec.tip_link)
    columns = [model.joints[model.getJointId(n)].idx_v for n in finger.joint_names]
    rng = np.random.default_rng(0)
    postures = finger.lower + rng.random((args.postures, 4)) * (finger.upper - finger.lower)
    configurations = [pin_q(model, hand, finger, q) for q in postures]
    reference = yourdfpy.URDF.load(str(URDF), load_meshes=False)
    few = postures[:max(1, args.postures // 10)]

    def yourdfpy_fk():
        for q in few:
            reference.update_cfg(dict(zip(finger.joint_names, q)))
            reference.get_transform(finger.spec.tip_link, reference.base_link)

    target = finger.pads(postures[:1])[0]
    current = 0.5 * (hand.lower + hand.upper)
    fk, ik = {'ours': [], 'pin': [], 'yourdfpy': []}, {'ours': [], 'pin': []}
    for _ in range(args.repeats):
        fk['ours'].append(median_time(lambda: finger.pads(postures), 1))
        fk['pin'].append(median_time(lambda: pin_fk(pin, model, data, frame, configurations), 1))
        fk['yourdfpy'].append(median_time(yourdfpy_fk, 1) * len(postures) / len(few))
        ik['ours'].append(median_time(lambda: hand.solve_ik(FINGER, np.eye(4), current, target), 1))
        first = starts(finger, current[finger.joint_indices])
        ik['pin'].append(median_time(lambda: pin_ik(pin, model, data, frame, finger, columns,
                                                    target, first), 1))
    fk = {k: statistics.median(v) for k, v in fk.items()}
    ik = {k: statistics.median(v) for k, v in ik.items()}
    theirs = pin_fk(pin, model, data, frame, configurations)
    agreement = np.abs(finger.pads(postures) - theirs).max()
    ours_ik = hand.solve_ik(FINGER, np.eye(4), current, target)
    pin_residual, _ = pin_ik(pin, model, data, frame, finger, columns, target,
                             starts(finger, current[finger.joint_indices]))
    imports = {'ours': import_time('yourdfpy'), 'pin': import_time('pinocchio')}
    sizes = {'ours': install_size('yourdfpy'), 'pin': install_size('pin')}

    print(f'FK of {FINGER}, {args.postures} postures: ours {fk["ours"] * 1e3:.2f} ms, '
          f'pinocchio {fk["pin"] * 1e3:.2f} ms (ratio pin/ours {fk["pin"] / fk["ours"]:.1f}), '
          f'yourdfpy scene graph ~{fk["yourdfpy"] * 1e3:.0f} ms (extrapolated from {len(few)}); '
          f'largest difference ours-pin {agreement:.1e} m')
    print(f'one IK solve: ours {ik["ours"] * 1e3:.2f} ms (residual {ours_ik.residual:.1e} m), '
          f'pinocchio DLS {ik["pin"] * 1e3:.2f} ms (residual {pin_residual:.1e} m); '
          f'ratio pin/ours {ik["pin"] / ik["ours"]:.2f}')
    print(f'load the hand: ours {load["ours"] * 1e3:.2f} ms, pinocchio {load["pin"] * 1e3:.2f} ms '
          f'(ratio pin/ours {load["pin"] / load["ours"]:.2f}); import: yourdfpy '
          f'{imports["ours"] * 1e3:.0f} ms, pinocchio {imports["pin"] * 1e3:.0f} ms')
    print(f'install size: yourdfpy and its requirements {sizes["ours"] / 1e6:.1f} MB, pin and its '
          f'requirements {sizes["pin"] / 1e6:.1f} MB (numpy, scipy not counted)')
    print(f'load averages: {os.getloadavg()}')
    print(f'RESULT fk_pin_vs_ours={fk["pin"] / fk["ours"]:.2f} ik_pin_vs_ours='
          f'{ik["pin"] / ik["ours"]:.2f} load_pin_vs_ours={load["pin"] / load["ours"]:.2f} '
          f'size_pin_vs_ours={sizes["pin"] / sizes["ours"]:.1f}')


if __name__ == '__main__':
    main()
