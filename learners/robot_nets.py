"""Robot policies for the learners: one actor-critic family with three history modes.

- ``"palm"``: the window encoder's mean latent z_t feeds the policy with o_t, pi(o_t, z_t); the
  critic reads (o_t, z_t) too (z detached, so only the actor and L_pred shape the encoder);
- ``"rnn"``: the GRU's final hidden state alone feeds the policy (no o_t concatenated), the RNN
  baseline of the seed (section D), its policy MLP widened to match PALM's parameter count;
- ``"mlp"``: no history, pi(o_t).

The actor is a TorchRL ``ProbabilisticActor`` (TanhNormal on [-1, 1]) over a TensorDictModule with
in_keys ``("history", "observation")``, so ``ClipPPOLoss`` recomputes log-probabilities from stored
windows. The policy uses z = mu (not a sample), so PPO's ratios are exact; the VAE's sampling lives
in the prediction loss.
"""

from __future__ import annotations

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

from learners.palm.modules import ActionDecoder, HistoryEncoder, PALMNetConfig

__all__ = ["MODES", "RobotActorNet", "RobotCriticNet", "build_robot_nets", "count_parameters"]

MODES = ("palm", "rnn", "mlp")


def _mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, out_dim))


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


class RobotActorNet(nn.Module):
    """(history [N, w, e], observation [N, obs]) -> (loc, scale) of the robot's action."""

    def __init__(self, config: PALMNetConfig, mode: str, encoder: HistoryEncoder | None, hidden: int) -> None:
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {list(MODES)}, got {mode!r}")
        self.mode, self.encoder = mode, encoder
        inputs = {"palm": config.obs_dim + config.latent_dim, "rnn": config.encoder_hidden, "mlp": config.obs_dim}[mode]
        self.body = _mlp(inputs, hidden, 2 * config.robot_act_dim)
        self.extract = NormalParamExtractor()

    def features(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        if self.mode == "mlp":
            return observation
        if self.mode == "rnn":
            _, hidden = self.encoder.gru(history)
            return hidden[-1]
        mu, _, _ = self.encoder(history, sample=False)
        return torch.cat((observation, mu), dim=-1)

    def forward(self, history: torch.Tensor, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.extract(self.body(self.features(history, observation)))


class RobotCriticNet(nn.Module):
    """State value from (history, observation): the actor's features, detached from the encoder."""

    def __init__(self, actor: RobotActorNet, config: PALMNetConfig, hidden: int) -> None:
        super().__init__()
        self.actor = [actor]  # a reference, not a submodule: the critic owns no encoder weights
        inputs = actor.body[0].in_features
        self.body = _mlp(inputs, hidden, 1)

    def forward(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            features = self.actor[0].features(history, observation)
        return self.body(features)


def build_robot_nets(config: PALMNetConfig, mode: str) -> dict[str, nn.Module]:
    """Encoder, decoder, actor (ProbabilisticActor), critic (ValueOperator) and the raw actor net."""
    encoder = HistoryEncoder(config) if mode in ("palm", "rnn") else None
    decoder = ActionDecoder(config) if mode == "palm" else None
    hidden = config.policy_hidden
    if mode == "rnn":  # widen the policy until it has at least PALM's parameter count
        reference = count_parameters(RobotActorNet(config, "palm", HistoryEncoder(config), hidden)) + count_parameters(ActionDecoder(config))
        while count_parameters(RobotActorNet(config, "rnn", encoder, hidden)) < reference:
            hidden += 4
    net = RobotActorNet(config, mode, encoder, hidden)
    module = TensorDictModule(net, in_keys=["history", "observation"], out_keys=["loc", "scale"])
    actor = ProbabilisticActor(
        module, in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True, log_prob_key="action_log_prob",
    )
    critic = ValueOperator(RobotCriticNet(net, config, config.policy_hidden), in_keys=["history", "observation"])
    return {"encoder": encoder, "decoder": decoder, "actor": actor, "critic": critic, "net": net}
