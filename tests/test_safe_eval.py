"""Config strings are data: rl-zoo3's own expressions parse, anything executable is refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch.nn
import yaml

from pam_gym.baselines.config import ALGOS, ConfigError, default_config_path, parse_config
from pam_gym.baselines.safe_eval import UnsafeExpressionError, literal

rl_zoo3 = pytest.importorskip("rl_zoo3")


def test_zoo_style_policy_kwargs_become_data_with_the_torch_activation_class() -> None:
    got = literal("dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, "
                  "net_arch=dict(pi=[64, 64], vf=[64, 64]))")
    assert got == {"log_std_init": -2, "ortho_init": False, "activation_fn": torch.nn.Tanh,
                   "net_arch": {"pi": [64, 64], "vf": [64, 64]}}


def test_a_dict_literal_string_is_read_like_rl_zoo3_normalize() -> None:
    assert literal("{'norm_obs': True, 'norm_reward': False, 'clip_obs': 10.0}") == {
        "norm_obs": True, "norm_reward": False, "clip_obs": 10.0}
    assert literal("(1, 'step')") == (1, "step")
    assert literal("-3.67") == -3.67


def _zoo_policy_kwargs() -> list[str]:
    folder = Path(rl_zoo3.__file__).parent / "hyperparams"
    found = []
    for algo in ALGOS:
        for section in yaml.safe_load((folder / f"{algo}.yml").read_text()).values():
            text = section.get("policy_kwargs")
            if isinstance(text, str):
                found.append(text)
    return found


def test_every_policy_kwargs_of_rl_zoo3s_own_ppo_sac_td3_files_parses() -> None:
    strings = _zoo_policy_kwargs()
    assert len(strings) > 20
    for text in strings:
        assert isinstance(literal(text), dict), text


@pytest.mark.parametrize("algo", ALGOS)
def test_the_shipped_hyperparameter_files_parse(algo: str) -> None:
    section = yaml.safe_load(default_config_path(algo).read_text())["PAM-Track-v0"]
    cfg = parse_config(algo, section, str(default_config_path(algo)))
    assert isinstance(cfg.policy_kwargs, dict)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("open('/tmp/pwned', 'w').write('x')", "open('/tmp/pwned', 'w').write"),
        ("__import__('os').system('touch /tmp/pwned')", "__import__('os').system"),
        ("dict(a=(lambda: 1)())", "is not allowed"),
        ("nn.Module", "nn.Module is not an allowed activation"),
        ("nn.Tanh.__subclasses__()", "call 'nn.Tanh.__subclasses__'"),
        ("torch.nn.Tanh", "'torch.nn.Tanh' is not allowed"),
        ("dict(**{'a': 1})", "keyword arguments only"),
        ("[x for x in range(3)]", "is not allowed"),
        ("{1: 2}", "dict keys must be strings"),
        ("2 ** 1000", "is not allowed"),
        ("dict(net_arch=[64, 64]", "not an expression"),
    ],
)
def test_anything_but_data_is_refused_naming_the_construct(text: str, needle: str) -> None:
    with pytest.raises(UnsafeExpressionError) as err:
        literal(text)
    assert needle in str(err.value)


def test_a_code_string_in_a_config_file_is_refused_and_runs_nothing(tmp_path: Path) -> None:
    target = tmp_path / "created"
    section = {"n_timesteps": 10, "policy_kwargs": f"open({str(target)!r}, 'w')"}
    with pytest.raises(ConfigError, match="policy_kwargs: cannot read") as err:
        parse_config("sac", section, "cfg.yml")
    assert "call 'open'" in str(err.value)
    assert not target.exists()
