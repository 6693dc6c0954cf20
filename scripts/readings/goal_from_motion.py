"""What reading a reacher person's goal from their motion would give: the strangers' member of a gate job
(its RMA phase-1 policy) acting on the goal as a rule or a posterior reads it from the person's pushes and
position, against the same policy on its trained reader and on the true goal (docs/new-people-motion.md).

    python scripts/readings/goal_from_motion.py RESULTS --row rma-gate-both-a100-transfer-fold-c16 --draws 0 \
        --rules position,push,goal --kappas 1 --reaches 1,0.1,0.2 --sigmas 0.1,0.2,0.3

RESULTS is a ``reproduce --preset protocol`` directory whose jobs kept their weights. Per draw, the job's
splits (IND, OOD, OOD-person) as the job was evaluated (the protocol's episodes, the job's seed), normalized
against the folder's references, with the member read as: ``adapter`` (as deployed); ``true`` (the scene's goal
and C_H); the ``--rules``: ``position`` (the goal in the direction of the person from their start), ``push`` (the
window's mean push where it is strong, else as ``position``), ``goal`` (the true goal); ``posterior-k*-r*`` (a
posterior over 72 goals on the circle, each push a scored kappa a . u, u the unit vector to the goal, counted
within ``reach`` m of the start; ``--kappas``, ``--reaches``); ``known-s*`` (a posterior over 72 goals under the
human networks of the 9 training draws, the person one of them, Gaussian noise sigma; ``known-step-s*``: each
step's action from any of them; ``--sigmas``). All but ``true`` read C_H as its train mean (``known``: the
posterior mean of the networks' C_H; ``--true-penalty``: each push posterior also with the true C_H).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from experiments.cli import draw_list
from readings_common import protocol_job_people, protocol_job_scores, start

START = np.array([0.0, 0.5])  #: the reacher person's start point (AssistiveReacher-v1's scene)


def rule_teacher(model, rule: str, prior: np.ndarray, penalty: float):
    """The teacher of ``model`` acting on factors read by ``rule`` from the robot's observation and window."""
    import torch

    from learners.rma import TeacherPolicy

    class RuleTeacher(TeacherPolicy):
        def _inputs(self, observation: np.ndarray):
            inputs = super(TeacherPolicy, self)._inputs(observation)
            offset = observation[:, 2:4] - START
            distance = np.linalg.norm(offset, axis=-1, keepdims=True)
            direction = np.where(distance > 0.02, offset / np.maximum(distance, 1e-9), prior)
            if rule == "goal":  # the true goal, C_H read as the rule's
                direction = self.env.privileged()["task"]
            if rule == "push":
                c = self.model.net_config
                pushes = inputs[0][:, :-1, c.obs_dim:c.obs_dim + c.human_act_dim].numpy().mean(1)
                strength = np.linalg.norm(pushes, axis=-1, keepdims=True)
                direction = np.where(strength > 0.2, pushes / np.maximum(strength, 1e-9), direction)
            factors = np.concatenate([direction, np.full((len(direction), 1), penalty)], axis=-1)
            self.inputs = (*inputs, torch.as_tensor(factors, dtype=torch.float32))
            return self.inputs

    return RuleTeacher(model)


def posterior_teacher(model, kappa: float, penalty: float, reach: float = 0.15, candidates: int = 72):
    """The teacher acting on the circular mean of a posterior over the goal angle: a uniform prior on the
    circle, each step's push a scored as kappa * a . u_k (u_k the unit vector from the person to goal k)."""
    import torch

    from learners.rma import TeacherPolicy

    angles = 2 * np.pi * np.arange(candidates) / candidates
    goals = START + 0.3 * np.stack([np.cos(angles), np.sin(angles)], -1)  # [K, 2]

    class PosteriorTeacher(TeacherPolicy):
        log_posterior: np.ndarray | None = None
        position: np.ndarray | None = None

        def reset(self, num_envs: int) -> None:
            super().reset(num_envs)
            self.log_posterior = np.zeros((num_envs, candidates))

        def start_episode(self, new_human: np.ndarray) -> None:
            super().start_episode(new_human)
            self.log_posterior = np.zeros((len(new_human), candidates))

        def _inputs(self, observation: np.ndarray):
            inputs = super(TeacherPolicy, self)._inputs(observation)
            if self.log_posterior is None or self.log_posterior.shape[0] != observation.shape[0]:
                self.log_posterior = np.zeros((observation.shape[0], candidates))
            self.position = observation[:, 2:4].copy()
            weights = np.exp(self.log_posterior - self.log_posterior.max(-1, keepdims=True))
            mean = (weights[..., None] * np.stack([np.cos(angles), np.sin(angles)], -1)).sum(1)
            direction = mean / np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-9)
            penalties = (self.env.privileged()["human_action_penalty"][:, None] if penalty is None
                         else np.full((len(direction), 1), penalty))
            factors = np.concatenate([direction, penalties], axis=-1)
            self.inputs = (*inputs, torch.as_tensor(factors, dtype=torch.float32))
            return self.inputs

        def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
            super().observe(human_action, robot_action)
            towards = goals[None] - self.position[:, None]  # [B, K, 2]
            towards /= np.maximum(np.linalg.norm(towards, axis=-1, keepdims=True), 1e-9)
            near = np.linalg.norm(self.position - START, axis=-1, keepdims=True) < reach  # far from every goal
            self.log_posterior = self.log_posterior + near * kappa * (towards * np.asarray(human_action)[:, None]).sum(-1)

    return PosteriorTeacher(model)


def known_humans_teacher(model, humans: list, penalties: list[float], sigma: float, candidates: int = 72,
                         per_step: bool = False):
    """The teacher acting on a posterior over the goal angle under a mixture of known human networks:
    hypothesis (h, k) predicts the person's action as human h's at goal k, on the person's observation
    rebuilt from the robot's (velocity by finite differences); the person is one of them, uniformly;
    C_H read as the posterior mean of the networks' penalties."""
    import torch

    from learners.rma import TeacherPolicy

    angles = 2 * np.pi * np.arange(candidates) / candidates
    directions = np.stack([np.cos(angles), np.sin(angles)], -1)
    goals = START + 0.3 * directions  # [K, 2]
    penalty_of = np.asarray(penalties)

    class KnownHumansTeacher(TeacherPolicy):
        log_likelihood: np.ndarray | None = None
        previous: np.ndarray | None = None
        state: np.ndarray | None = None

        def _fresh(self, rows: int) -> None:
            self.log_likelihood = np.zeros((rows, len(humans), candidates))
            self.previous = None

        def reset(self, num_envs: int) -> None:
            super().reset(num_envs)
            self._fresh(num_envs)

        def start_episode(self, new_human: np.ndarray) -> None:
            super().start_episode(new_human)
            self._fresh(len(new_human))

        def _inputs(self, observation: np.ndarray):
            inputs = super(TeacherPolicy, self)._inputs(observation)
            if self.log_likelihood is None or self.log_likelihood.shape[0] != observation.shape[0]:
                self._fresh(observation.shape[0])
            position = observation[:, 2:4]
            velocity = np.zeros_like(position) if self.previous is None else (position - self.previous) / 0.1
            self.previous = position.copy()
            self.state = np.concatenate([position, velocity, observation[:, 4:8]], -1)  # the person's, less the goal
            flat = self.log_likelihood.reshape(len(observation), -1)
            weights = np.exp(flat - flat.max(-1, keepdims=True)).reshape(self.log_likelihood.shape)
            weights /= weights.sum((1, 2), keepdims=True)
            mean = (weights.sum(1)[..., None] * directions).sum(1)
            direction = mean / np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-9)
            penalty = (weights.sum(2) * penalty_of).sum(1, keepdims=True)
            factors = np.concatenate([direction, penalty], axis=-1)
            self.inputs = (*inputs, torch.as_tensor(factors, dtype=torch.float32))
            return self.inputs

        def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
            super().observe(human_action, robot_action)
            rows = len(self.state)
            hypotheses = np.concatenate([np.repeat(self.state[:, None], candidates, 1),
                                         np.broadcast_to(goals, (rows, candidates, 2))], -1).reshape(rows * candidates, -1)
            step = np.zeros((rows, len(humans), candidates))
            for h, human in enumerate(humans):
                predicted = human(hypotheses).reshape(rows, candidates, -1)
                step[:, h] = -((predicted - np.asarray(human_action)[:, None]) ** 2).sum(-1) / (2 * sigma ** 2)
            if per_step:  # each step's action from any known human: the goal's evidence is the step's mixture
                top = step.max(1, keepdims=True)
                mixture = top + np.log(np.exp(step - top).mean(1, keepdims=True))
                self.log_likelihood += mixture
            else:
                self.log_likelihood += step

    return KnownHumansTeacher(model)


def known_humans(results: str, spec: str, draws: list[int]) -> tuple[list, list[float]]:
    """Every train run's human network of ``draws`` and its C_H."""
    from readings_common import protocol_draw

    humans, penalties = [], []
    for draw in draws:
        population = protocol_draw(results, spec, f"{spec}@{draw}")
        seen = set()
        for member in population.members("train"):
            if member.run not in seen:
                seen.add(member.run)
                humans.append(population.human(member))
                penalties.append(float(member.condition["human_action_penalty"]))
    return humans, penalties


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", default="reacher-far")
    parser.add_argument("--row", required=True, help="a gate row with a transferable strangers' member")
    parser.add_argument("--member", default="strangers", help="the member folder of the job read")
    parser.add_argument("--draws", type=draw_list, default=(0, 1, 2))
    parser.add_argument("--rules", type=lambda v: [x for x in v.split(",") if x], default=["position", "push"])
    parser.add_argument("--kappas", type=lambda v: [float(x) for x in v.split(",") if x], default=[1.0, 3.0])
    parser.add_argument("--reaches", type=lambda v: [float(x) for x in v.split(",") if x], default=[0.15])
    parser.add_argument("--true-penalty", action="store_true", help="also each posterior with the true C_H")
    parser.add_argument("--sigmas", type=lambda v: [float(x) for x in v.split(",") if x], default=[])
    parser.add_argument("--json", help="write every reading to this file")
    args = parser.parse_args()
    start()
    from learners.rma import RMAParam, TeacherPolicy

    out = {}
    for draw in args.draws:
        run = os.path.join(args.results, "runs", f"{args.spec}@{draw}", f"{args.row}-s{draw}", args.member)
        splits = protocol_job_people(args.results, args.spec, args.row, draw)
        deployed = RMAParam.load(run)
        train_goals = [member.condition["goal_angle"] for member in splits[0][2]]
        mean = np.array([np.cos(train_goals).mean(), np.sin(train_goals).mean()])
        prior = mean / np.linalg.norm(mean)
        penalty = float(np.mean([member.condition["human_action_penalty"] for member in splits[0][2]]))
        readers = {"adapter": deployed}
        teacher_model = RMAParam.load(run).model
        teacher_model.set_student(False)
        readers["true"] = TeacherPolicy(teacher_model)
        for rule in args.rules:
            model = RMAParam.load(run).model
            model.set_student(False)
            readers[rule] = rule_teacher(model, rule, prior, penalty)
        for kappa in args.kappas:
            for reach in args.reaches:
                model = RMAParam.load(run).model
                model.set_student(False)
                readers[f"posterior-k{kappa:g}-r{reach:g}"] = posterior_teacher(model, kappa, penalty, reach)
                if args.true_penalty:
                    model = RMAParam.load(run).model
                    model.set_student(False)
                    readers[f"posterior-k{kappa:g}-r{reach:g}-trueC"] = posterior_teacher(model, kappa, None, reach)
        if args.sigmas:
            with open(os.path.join(os.path.dirname(run), "evaluation.json"), encoding="utf-8") as handle:
                person_draw = int(json.load(handle)["person_draw"].split("@")[1])
            humans, penalties = known_humans(args.results, args.spec, [d for d in range(10) if d != person_draw])
            for sigma in args.sigmas:
                model = RMAParam.load(run).model
                model.set_student(False)
                readers[f"known-s{sigma:g}"] = known_humans_teacher(model, humans, penalties, sigma)
                model = RMAParam.load(run).model
                model.set_student(False)
                readers[f"known-step-s{sigma:g}"] = known_humans_teacher(model, humans, penalties, sigma, per_step=True)
        out[draw] = {name: protocol_job_scores(splits, draw, policy) for name, policy in readers.items()}
        sys.stdout.write(f"{args.spec}@{draw}: " + " | ".join(
            f"{name} " + " ".join(f"{s} {v:.3f}" for s, v in scores.items()) for name, scores in out[draw].items()) + "\n")
        sys.stdout.flush()
    for name in out[args.draws[0]]:
        means = {s: float(np.mean([out[d][name][s] for d in args.draws])) for s in out[args.draws[0]][name]}
        sys.stdout.write(f"mean {name}: " + " ".join(f"{s} {v:.3f}" for s, v in means.items())
                         + f" kept {means['OOD-person'] / means['IND']:.2f}\n")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(out, handle, indent=1)


if __name__ == "__main__":
    main()
