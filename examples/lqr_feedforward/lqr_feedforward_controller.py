"""An LQR with gravity feed-forward for the 3-DOF helicopter: a standalone rclpy node.

Not heli-sil's code: it uses only rclpy, numpy, scipy and the graph's standard messages
(heli-sil's docs/controller_contract.md), and its own textbook model (Quanser's decoupled
linear model, not heli-sil's). x = [θ, φ, ψ, θ', φ', ψ', ∫e_θ, ∫e_ψ]; rates by differences.
"""
import os

import numpy as np
import rclpy
import scipy.linalg
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

KF, MH, MW, LA, LW, LH, G, DT = 0.1188, 1.426, 1.924, 0.6604, 0.4699, 0.1778, 9.81, 0.01
JE, JP, GM = MH * LA**2 + MW * LW**2, MH * LH**2, (MH * LA - MW * LW) * G  # GM > 0: body-heavy
A = np.zeros((8, 8))
A[0:3, 3:6], A[5, 1], A[6, 0], A[7, 2] = np.eye(3), -GM / JE, 1.0, 1.0
B = np.zeros((8, 2))
B[3], B[4] = KF * LA / JE, [KF * LH / JP, -KF * LH / JP]
Q, R = np.diag([200.0, 50.0, 2000.0, 20.0, 2.0, 500.0, 100.0, 50.0]), np.eye(2)
K = np.linalg.solve(R, B.T @ scipy.linalg.solve_continuous_are(A, B, Q, R))


class LqrFeedForward:
    """u = V_gravity(θ) - K (x - x_ref); one call per state, at DT."""

    def __init__(self) -> None:
        self.last_q, self.integral = None, np.zeros(2)

    def step(self, q: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray) -> np.ndarray:
        """The command [V_front, V_rear] for angles q and the reference [θ, ψ] of its sample."""
        rates = np.zeros(3) if self.last_q is None else (q - self.last_q) / DT
        self.last_q = q
        error = q[[0, 2]] - ref_pos
        self.integral += error * DT
        dx = np.concatenate([[error[0], q[1], error[1]], rates - [ref_vel[0], 0.0, ref_vel[1]],
                             self.integral])
        return GM * np.cos(q[0]) / (2 * KF * LA) - K @ dx  # [front, rear] volts


def main() -> None:
    """Answer each /joint_states with its /voltages, until SIGINT."""
    rclpy.init()
    node = rclpy.create_node("lqr_feedforward_controller")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(JointState, "/voltages", qos)
    law, reference, waiting = LqrFeedForward(), {}, []  # reference: stamp ns -> (pos, vel)
    readers = int(os.environ.get("HELI_SIL_MIN_SUBSCRIBERS", "2"))  # the plant, the recorder..

    def on_reference(msg: JointTrajectory) -> None:
        t0 = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        for p in msg.points:
            t = t0 + p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
            reference[t] = (np.array(p.positions), np.array(p.velocities))
        answer_waiting()

    def answer_waiting() -> None:  # in order, once the reference and every reader are there
        while waiting and pub.get_subscription_count() >= readers:
            state = waiting[0]
            t = state.header.stamp.sec * 10**9 + state.header.stamp.nanosec
            if t not in reference:
                return
            waiting.pop(0)
            q = np.array([state.position[state.name.index(n)] for n in ("pitch", "roll", "yaw")])
            cmd = JointState(name=["front_motor", "rear_motor"])
            cmd.header.stamp = state.header.stamp  # the state this command answers
            cmd.effort = [float(v) for v in law.step(q, *reference.pop(t))]
            pub.publish(cmd)

    node.create_subscription(JointState, "/joint_states",
                             lambda s: (waiting.append(s), answer_waiting()), qos)
    node.create_subscription(JointTrajectory, "/reference", on_reference, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    node.create_timer(0.05, answer_waiting)  # the recorder may match after the first state
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):  # SIGINT: the run is over
        pass
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
