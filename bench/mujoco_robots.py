#!/usr/bin/env python3
"""rllab's Gather robots in MuJoCo, driven as `praxis bench sim --against-mujoco` drives
Praxis's rapier robots, so the two simulators' robots are compared in one window.

`praxis bench sim --against-mujoco` runs this script (in a virtual environment it makes on
demand, never in tests). The models are HiPPO's code's (rllab-finetuning's
`vendor/mujoco_models/snake.xml` and `low_gear_ratio_ant.xml`) written for today's MuJoCo,
which no longer reads `coordinate="local"` (the default now) or `collision="predefined"`
(the snake's "no contacts", now a disabled flag); every body, joint, actuator, option and
default is the files'.

- snake: five capsules (length 1, radius 0.1, density 1000), a root of two slides and a
  hinge, four hinges of +-100 degrees with motors of ctrlrange +-50, a medium of density
  4000 and viscosity 0.1; Euler at 1 ms, frame skip 50 (an env step is 0.05 s).
- ant: a torso sphere and four two-joint legs of density 5, armature 1 and damping 1 on
  every leg joint, motors of gear 30, friction 1 on a plane; RK4 at 10 ms, frame skip 1.

Drives, from the models' initial pose without noise, an action in [-1, 1] (rllab's
`normalize` scales it to the ctrlrange):
- gait:   Praxis's open-loop gait (the snake's serpentine, 400 steps; the ant's trot,
          1000 steps), written out below as `locomotion::snake::serpentine` and
          `locomotion::ant::trot` are;
- random: actions uniform in [-1, 1], one draw per env step, --random-steps steps, over
          --seeds episodes (numpy's generator: the draws differ from Praxis's, so only the
          statistics compare); for the ant, also the share of episodes that fell
          (the torso's height left [0.3, 1.0], `ant_env.py`'s end);
- rest:   zero action for 10,000 steps.

Prints one JSON line per robot and drive: the centre of mass's displacement in the plane,
the ant's torso height at the end, and the microseconds of one env step on one core.
"""

import argparse
import json
import time

import mujoco
import numpy as np

SNAKE_XML = """
<mujoco model="snake">
  <compiler inertiafromgeom="true" angle="degree"/>
  <option timestep="0.001" density="4000" viscosity="0.1" integrator="Euler" iterations="1000">
    <flag warmstart="disable" contact="disable"/>
  </option>
  <worldbody>
    <body name="torso" pos="0 0 0">
      <geom name="torso" type="capsule" fromto="1.5 0 0 0.5 0 0" size="0.1" density="1000"/>
      <joint pos="0 0 0" type="slide" name="slider1" axis="1 0 0"/>
      <joint pos="0 0 0" type="slide" name="slider2" axis="0 1 0"/>
      <joint name="rot" type="hinge" pos="0 0 0" axis="0 0 1"/>
      <body name="mid" pos="0.5 0 0">
        <geom name="mid" type="capsule" fromto="0 0 0 -1 0 0" size="0.1" density="1000"/>
        <joint name="rot2" type="hinge" pos="0 0 0" axis="0 0 1" range="-100 100" limited="true"/>
        <body name="back" pos="-1 0 0">
          <geom name="back" type="capsule" fromto="0 0 0 -1 0 0" size="0.1" density="1000"/>
          <joint name="rot3" type="hinge" pos="0 0 0" axis="0 0 1" range="-100 100" limited="true"/>
          <body name="back2" pos="-1 0 0">
            <geom name="back2" type="capsule" fromto="0 0 0 -1 0 0" size="0.1" density="1000"/>
            <joint name="rot4" type="hinge" pos="0 0 0" axis="0 0 1" range="-100 100" limited="true"/>
            <body name="back3" pos="-1 0 0">
              <geom name="back3" type="capsule" fromto="0 0 0 -1 0 0" size="0.1" density="1000"/>
              <joint name="rot5" type="hinge" pos="0 0 0" axis="0 0 1" range="-100 100" limited="true"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="rot2" ctrllimited="true" ctrlrange="-50 50"/>
    <motor joint="rot3" ctrllimited="true" ctrlrange="-50 50"/>
    <motor joint="rot4" ctrllimited="true" ctrlrange="-50 50"/>
    <motor joint="rot5" ctrllimited="true" ctrlrange="-50 50"/>
  </actuator>
</mujoco>
"""


def ant_leg(n, x, y, ankle_axis, ankle_range):
    return f"""
      <body name="leg_{n}" pos="0 0 0">
        <geom fromto="0 0 0 {0.2 * x} {0.2 * y} 0" size="0.08" type="capsule"/>
        <body name="aux_{n}" pos="{0.2 * x} {0.2 * y} 0">
          <joint axis="0 0 1" name="hip_{n}" pos="0 0 0" range="-30 30" type="hinge"/>
          <geom fromto="0 0 0 {0.2 * x} {0.2 * y} 0" size="0.08" type="capsule"/>
          <body pos="{0.2 * x} {0.2 * y} 0">
            <joint axis="{ankle_axis}" name="ankle_{n}" pos="0 0 0" range="{ankle_range}" type="hinge"/>
            <geom fromto="0 0 0 {0.4 * x} {0.4 * y} 0" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>"""


ANT_XML = f"""
<mujoco model="ant">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option integrator="RK4" timestep="0.01"/>
  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom conaffinity="0" condim="3" density="5.0" friction="1 0.5 0.5" margin="0.01"/>
  </default>
  <worldbody>
    <geom conaffinity="1" condim="3" name="floor" pos="0 0 0" size="40 40 40" type="plane"/>
    <body name="torso" pos="0 0 0.75">
      <geom name="torso_geom" pos="0 0 0" size="0.25" type="sphere"/>
      <joint armature="0" damping="0" limited="false" margin="0.01" name="root" pos="0 0 0" type="free"/>
      {ant_leg(1, 1, 1, "-1 1 0", "30 70")}
      {ant_leg(2, -1, 1, "1 1 0", "-70 -30")}
      {ant_leg(3, -1, -1, "-1 1 0", "-70 -30")}
      {ant_leg(4, 1, -1, "1 1 0", "30 70")}
    </body>
  </worldbody>
  <actuator>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_4" gear="30"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_4" gear="30"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_1" gear="30"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_1" gear="30"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_2" gear="30"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_2" gear="30"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_3" gear="30"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_3" gear="30"/>
  </actuator>
</mujoco>
"""

# The XML's init_qpos: the torso at 0.55 m, upright, the ankles folded down.
ANT_INIT_QPOS = [0.0, 0.0, 0.55, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0]


def serpentine(t):
    return np.sin(0.1 * t - 1.5 * np.arange(4))


def trot(t):
    # locomotion::ant::trot: diagonal pairs in antiphase at 0.5 Hz and 0.8 of full torque,
    # each ankle a quarter period ahead of its hip, mapped to the actuator order.
    phase = 2.0 * np.pi * t * 0.01 * 0.5
    backwards = [1.0, 1.0, -1.0, -1.0]
    down = [1.0, -1.0, -1.0, 1.0]
    joints = np.zeros(8)
    for leg in range(4):
        pair = 0.0 if leg % 2 == 0 else np.pi
        joints[2 * leg] = 0.8 * backwards[leg] * np.sin(phase + pair)
        joints[2 * leg + 1] = 0.8 * down[leg] * np.sin(phase + pair + np.pi / 2)
    return joints[[6, 7, 0, 1, 2, 3, 4, 5]]


class Robot:
    def __init__(self, name):
        self.name = name
        if name == "snake_gather":
            self.model = mujoco.MjModel.from_xml_string(SNAKE_XML)
            self.frame_skip, self.gain, self.gait, self.gait_steps = 50, 50.0, serpentine, 400
        else:
            self.model = mujoco.MjModel.from_xml_string(ANT_XML)
            self.frame_skip, self.gain, self.gait, self.gait_steps = 1, 1.0, trot, 1000
        self.act_dim = self.model.nu

    def drive(self, actions):
        """(displacement of the centre of mass in the plane, the torso's final height,
        whether it fell, µs per env step)."""
        data = mujoco.MjData(self.model)
        if self.name == "ant_gather":
            data.qpos[:] = ANT_INIT_QPOS
        mujoco.mj_forward(self.model, data)
        start = data.subtree_com[1][:2].copy()
        fell = False
        began = time.perf_counter()
        steps = 0
        for a in actions:
            data.ctrl[:] = self.gain * np.clip(a, -1.0, 1.0)
            mujoco.mj_step(self.model, data, nstep=self.frame_skip)
            steps += 1
            if self.name == "ant_gather" and not 0.3 <= data.qpos[2] <= 1.0:
                fell = True
                break
        us = (time.perf_counter() - began) * 1e6 / max(steps, 1)
        # mj_step leaves the derived positions one timestep behind qpos: refresh them.
        mujoco.mj_forward(self.model, data)
        return data.subtree_com[1][:2] - start, float(data.xpos[1][2]), fell, us


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--robots", default="snake_gather,ant_gather")
    p.add_argument("--random-steps", type=int, default=2000)
    p.add_argument("--seeds", type=int, default=8)
    args = p.parse_args()
    for name in args.robots.split(","):
        robot = Robot(name)
        d, z, fell, us = robot.drive([robot.gait(t) for t in range(robot.gait_steps)])
        print(json.dumps({"simulator": "mujoco", "task": name, "drive": "gait", "steps": robot.gait_steps,
                          "dx": float(d[0]), "dy": float(d[1]), "height": z, "fell": fell, "us_per_step": us}))
        nets, falls, times = [], 0, []
        for seed in range(args.seeds):
            rng = np.random.default_rng(seed)
            d, z, fell, us = robot.drive(rng.uniform(-1.0, 1.0, size=(args.random_steps, robot.act_dim)))
            nets.append(float(np.linalg.norm(d)))
            falls += int(fell)
            times.append(us)
        print(json.dumps({"simulator": "mujoco", "task": name, "drive": "random", "steps": args.random_steps,
                          "episodes": args.seeds, "net_m_mean": float(np.mean(nets)), "net_m_min": float(np.min(nets)),
                          "net_m_max": float(np.max(nets)), "fell": falls, "us_per_step": float(np.median(times))}))
        d, z, fell, us = robot.drive([np.zeros(robot.act_dim)] * 10000)
        print(json.dumps({"simulator": "mujoco", "task": name, "drive": "rest", "steps": 10000,
                          "dx": float(d[0]), "dy": float(d[1]), "height": z, "fell": fell, "us_per_step": us}))


if __name__ == "__main__":
    main()
