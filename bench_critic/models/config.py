"""The ``models`` section of a scenario: network shapes and training settings."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from bench_critic.config_base import MAX_COUNT, PositiveInt, Strict

Probability = Annotated[float, Field(ge=0, lt=1)]


class TrainConfig(Strict):
    """Adam on minibatches; the epoch with the lowest loss on held-out episodes is kept."""

    lr: Annotated[float, Field(gt=0)] = 1e-3
    weight_decay: Annotated[float, Field(ge=0)] = 0.0
    batch_size: PositiveInt = 256
    max_epochs: PositiveInt = 150
    patience: PositiveInt = 12
    # Episodes of the training split held out for early stopping (never the evaluation episodes).
    val_fraction: Annotated[float, Field(gt=0, lt=1)] = 0.15


class TransitionConfig(Strict):
    """The paper's network: 2 hidden layers of 128 ReLU units, 10 % dropout (section V-A).

    The default is the paper's stated 128 units (the authors' released model used 512): 128 is what
    the paper evaluated, and it keeps batched prediction and training cheap on two cores.
    """

    hidden: PositiveInt = 128
    layers: PositiveInt = 2
    dropout: Probability = 0.1
    train: TrainConfig = TrainConfig()


class EnsembleConfig(Strict):
    """M independently initialized networks, each trained on a bootstrap resample of the episodes."""

    members: Annotated[int, Field(ge=2, le=MAX_COUNT)] = 5
    bootstrap: bool = True


class MCDropoutConfig(Strict):
    """Stochastic forward passes with dropout left on."""

    passes: Annotated[int, Field(ge=2, le=MAX_COUNT)] = 20


class ClassifierConfig(Strict):
    """Probability that a transition fails (drop, overload, limit), trained with class balancing."""

    hidden: PositiveInt = 64
    layers: PositiveInt = 2
    dropout: Probability = 0.1
    # The planner refuses transitions whose failure probability exceeds this.
    threshold: Annotated[float, Field(gt=0, lt=1)] = 0.5
    train: TrainConfig = TrainConfig(max_epochs=60, patience=8)


class ModelsConfig(Strict):
    """Everything that determines the learned models of a scenario."""

    # Fraction of the H_model episodes the transition model and classifier train on.
    data_fraction: Annotated[float, Field(gt=0, le=1)] = 1.0
    transition: TransitionConfig = TransitionConfig()
    ensemble: EnsembleConfig = EnsembleConfig()
    mc_dropout: MCDropoutConfig = MCDropoutConfig()
    classifier: ClassifierConfig = ClassifierConfig()
