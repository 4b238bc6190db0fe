"""Speed of the learned models (``tox -e bench``): predict throughput against a bare torch forward."""


import numpy as np
import pytest
import torch

from bench_critic.models.config import TrainConfig, TransitionConfig
from bench_critic.models.nets import Standardizer, fold, mlp
from bench_critic.models.train import train
from bench_critic.models.transition import TransitionModel

from conftest import median_seconds

pytestmark = [pytest.mark.benchmark, pytest.mark.usefixtures("one_torch_thread")]


def _model():
    torch.manual_seed(0)
    net = mlp(6, 4, 128, 2, 0.1)
    x = torch.randn(1000, 6)
    return TransitionModel([fold(net, Standardizer.fit(x), Standardizer.fit(torch.randn(1000, 4)))],
                           TransitionConfig())


@pytest.mark.parametrize("batch", [1, 64, 1024, 16384])
def test_predict_throughput_vs_bare_forward(benchmark, batch):
    model = _model()
    rng = np.random.default_rng(0)
    states = rng.normal(size=(batch, 4)) * [10, 10, 2, 2] + [0, -70, 5, 5]
    actions = rng.uniform(-1, 1, size=(batch, 2))
    inner = max(1, 4096 // batch)  # calls per timing, so small batches are timed over many calls

    def predict():
        for _ in range(inner):
            model.predict(states, actions)

    benchmark.pedantic(predict, rounds=20, iterations=1, warmup_rounds=2)
    ours = median_seconds(predict, 20) / inner  # measured here too, so the ratio holds with --benchmark-disable
    x = torch.from_numpy(np.concatenate([states, actions], axis=1).astype(np.float32))
    net = model.nets[0]

    def bare():
        with torch.inference_mode():
            for _ in range(inner):
                net(x)

    base = median_seconds(bare, 20) / inner
    benchmark.extra_info.update(batch=batch, states_per_s=round(batch / ours), bare_states_per_s=round(batch / base),
                                ratio_to_bare=round(ours / base, 3))
    print(f"\nbatch {batch:>5}: predict {batch / ours:>12,.0f} states/s, bare forward {batch / base:>12,.0f} "
          f"states/s, time ratio {ours / base:.2f}")


def test_training_samples_per_second(benchmark):
    rng = torch.Generator().manual_seed(0)
    x, y = torch.randn(40_000, 6, generator=rng), torch.randn(40_000, 4, generator=rng)
    cfg = TrainConfig(max_epochs=2, patience=5)
    result = {}

    def fit():
        result["r"] = train(lambda: mlp(6, 4, 128, 2, 0.1), x, y, x[:2000], y[:2000], cfg, seed=0)

    benchmark.pedantic(fit, rounds=3, iterations=1)
    rate = result["r"].samples_per_s
    benchmark.extra_info.update(samples_per_s=round(rate))
    print(f"\ntraining: {rate:,.0f} samples/s (batch 256, Adam, one thread)")
