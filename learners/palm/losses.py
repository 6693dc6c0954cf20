"""PALM's loss terms as TorchRL loss modules: a TensorDict in, ``loss_*`` terms out.

- :class:`PredictionLoss`: L_pred = E ||D(z) - a^H_t||^2 + c_KL * KL(q(z | window) || N(0, I)), with
  z from the encoder over the robot's history window (the paper's Eq. 2 and section D.2);
- :class:`PALMLoss`: the training objective, lambda_PPO L_PPO + lambda_BC L_BC (from
  :class:`~learners.objectives.PPOBCLoss`) + lambda_pred L_pred (0.1 / 1 / 0.1 in the paper).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from learners.objectives import PPOBCLoss
from learners.palm.modules import ActionDecoder, HistoryEncoder
from learners.rl.gaussian import kl_to_standard_normal

__all__ = ["PredictionLoss", "PALMLoss"]


class PredictionLoss(LossModule):
    """Predict the human's action at step t from the window ending at o_t (``loss_pred``: the squared
    error; ``loss_kl``: c_KL times the KL; ``kl``: the KL, detached). With ``read_encoder_state`` (PALM's
    training loss, which has just run the model's feature pass) the encoder's summary of the window is
    read from ``encoder_state`` (one GRU pass for the policy and L_pred); otherwise, and always in
    adaptation, whose encoder changes every step, it is computed from ``history``."""

    @dataclass
    class _AcceptedKeys:
        history: NestedKey = ("robot", "history")  #: the robot's history window ending at o_t
        encoder_state: NestedKey = "encoder_state"  #: the encoder's summary of it (read with ``read_encoder_state``)
        human_action: NestedKey = ("human", "action")  #: the human's action at step t (the target)

    default_keys = _AcceptedKeys

    def __init__(self, encoder: HistoryEncoder, decoder: ActionDecoder, kl_coeff: float = 0.1, *,
                 read_encoder_state: bool = False) -> None:
        super().__init__()
        self.encoder, self.decoder = encoder, decoder
        self.kl_coeff, self.read_encoder_state = kl_coeff, read_encoder_state

    def _forward_value_estimator_keys(self, **kwargs: Any) -> None:
        pass  # no value estimator

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        summary = tensordict.get(keys.encoder_state, None) if self.read_encoder_state else None
        if summary is None:
            window = tensordict.get(keys.history)
            summary = self.encoder.summary(window.reshape(-1, *window.shape[-2:]))
        summary = summary.reshape(-1, summary.shape[-1])
        target = tensordict.get(keys.human_action).reshape(summary.shape[0], -1)
        mu, log_sigma, z = self.encoder.heads(summary)
        error = (self.decoder(z) - target).pow(2).sum(-1).mean()
        kl = kl_to_standard_normal(mu, log_sigma).mean()
        return TensorDict({"loss_pred": error, "loss_kl": self.kl_coeff * kl, "kl": kl.detach()}, batch_size=[])


class PALMLoss(PPOBCLoss):
    """PPO + BC on the policy, and the prediction loss on the encoder and decoder (``loss_pred`` =
    lambda_pred (L_pred + c_KL KL)); ``pred`` and ``kl`` are the unweighted parts."""

    @dataclass
    class _AcceptedKeys(PPOBCLoss._AcceptedKeys):
        human_action: NestedKey = "human_action"  #: the human's action at step t (L_pred's target)

    default_keys = _AcceptedKeys
    loss_keys = ("loss_ppo", "loss_bc", "loss_pred")

    def __init__(self, model: Any, config: Any) -> None:
        super().__init__(model, config)
        self.prediction = PredictionLoss(model.encoder, model.decoder, config.kl_coeff, read_encoder_state=True)
        self.lambda_pred = config.lambda_pred
        self._forward_value_estimator_keys()

    def _forward_value_estimator_keys(self, **kwargs: Any) -> None:
        super()._forward_value_estimator_keys(**kwargs)
        prediction = getattr(self, "prediction", None)  # not made yet when the base sets its parts' keys
        if prediction is not None:
            # history and encoder_state: the model's input and its feature pass's output, under its names
            prediction.set_keys(history="history", encoder_state="encoder_state", human_action=self.tensor_keys.human_action)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        outputs = self.model_outputs(tensordict)
        out = self.ppo_bc_terms(outputs)
        prediction = self.prediction(outputs)
        out.set("loss_pred", self.lambda_pred * (prediction["loss_pred"] + prediction["loss_kl"]))
        out.set("pred", prediction["loss_pred"].detach())
        out.set("kl", prediction["kl"])
        return out
