"""A minimal viser arm

The robot, one MuJoCo plant and one controller in a plain loop: the physics stepped at 1080 Hz in real time, the
links' meshes (trimesh, from the MJCF's visual geoms) moved in viser at 30 Hz. No threads, no GUI, no gate: the
browser lab (`opspace-lab serve`) adds those. Open the printed address in a browser.

    python examples/05_minimal_viser_arm.py --controller 6 --task figure8_slow
"""

import argparse
import time

import numpy as np
import trimesh
import viser

import opspace_lab as osl
from opspace_lab.model.geometry import visual_geoms

C = trimesh.creation  # MuJoCo's sizes are half-lengths: (radius, half-height), the box's half-extents
SHAPES = {"box": lambda s: C.box(2 * s), "sphere": lambda s: C.icosphere(radius=s[0]),
          "cylinder": lambda s: C.cylinder(s[0], 2 * s[1]), "capsule": lambda s: C.capsule(2 * s[1], s[0])}


def body_mesh(geoms) -> trimesh.Trimesh:
    """A body's geoms as one mesh in the body's frame, each in its own colour."""
    parts = [SHAPES[g.kind](g.size) for g in geoms]
    for m, g in zip(parts, geoms):
        m.apply_transform(trimesh.transformations.translation_matrix(g.pos)
                          @ trimesh.transformations.quaternion_matrix(g.quat))  # w x y z, as MuJoCo's
        m.visual.vertex_colors = (255 * g.rgba).astype(np.uint8)
    return trimesh.util.concatenate(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", type=int, default=6, choices=range(1, 9))
    parser.add_argument("--task", default="figure8_slow", choices=list(osl.TASKS))
    parser.add_argument("--port", type=int, default=8080)
    parser.add_argument("--seconds", type=float, default=60.0, help="how long to run [s of sim time]")
    args = parser.parse_args()
    if not args.seconds > 0:
        parser.error(f"--seconds must be > 0, got {args.seconds}")
    robot, task = osl.load_robot(), osl.get_task(args.task)
    sim = osl.Simulation(robot)
    sim.reset(robot.q_default)  # the paper's start posture; the task is centred on its hand pose
    gains = osl.paper_gains(args.controller, task.setting, robot)
    ctrl = osl.make_controller(args.controller, osl.controller_model(robot), gains)
    center, quat0 = sim.hand_position(), sim.hand_quat()
    server, geoms = viser.ViserServer(host="127.0.0.1", port=args.port), visual_geoms(sim.model)
    links = [server.scene.add_mesh_trimesh(f"/arm/{b}", body_mesh([g for g in geoms if g.body == b]))
             for b in ["world", *sim.body_names]]  # the fixed base ("world") first, then the moving links
    print(f"viser: http://127.0.0.1:{server.get_port()}", flush=True)
    errors, start = [], time.perf_counter()
    for frame in range(1, int(args.seconds * 30) + 1):
        for _ in range(round(osl.PHYSICS_RATE / 30)):  # 1/30 s of physics, a control step every physics step
            target = task.target(sim.time % task.duration if task.loop else sim.time, center, quat0)
            errors.append(np.linalg.norm(target.p - sim.hand_position()))  # |p_d - p| [m] at this instant
            sim.step(ctrl.torque(sim.q(), sim.qd(), target, sim.dt))
        xpos, xquat = sim.body_poses()
        with server.atomic():  # the frame's link poses in one message
            for h, p, q in zip(links[1:], xpos, xquat):
                h.position, h.wxyz = p, q
        time.sleep(max(0.0, start + frame / 30 - time.perf_counter()))  # hold real time
    wall = time.perf_counter() - start
    print(f"{sim.time:.2f} s of sim time in {wall:.2f} s (real-time factor {sim.time / wall:.2f}); "
          f"RMS hand error {1e3 * np.sqrt(np.mean(np.square(errors))):.3f} mm")
    server.stop()


if __name__ == "__main__":
    main()
