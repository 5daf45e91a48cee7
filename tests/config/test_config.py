"""Configuration loading: every shipped YAML loads; bad values name their YAML path."""

from pathlib import Path

import pytest
from pydantic import ValidationError

from app import config
from app.errors import ConfigError


def test_default_loads():
    """default.yaml validates into the typed model."""
    cfg = config.load()
    assert cfg.loop.rate_hz == 1000
    assert len(cfg.controller.m) == 6


@pytest.mark.parametrize("name", config.list_experiments())
def test_every_experiment_preset_loads(name):
    """Each preset in experiments/ merges over default.yaml and validates."""
    cfg = config.load(name)
    assert cfg.experiment.name == name


def test_every_yaml_in_config_parses():
    """No YAML file under config/ is left unparsed or invalid."""
    files = list(Path(config.CONFIG_DIR).rglob("*.yaml"))
    assert files
    for path in files:
        config.read_yaml(path)


def test_negative_damping_names_path_and_bound():
    """A negative damping names controller.C[2] and the allowed bound."""
    with pytest.raises(ConfigError, match=r"controller\.C\[2\]: must be >= 0.0, got -1"):
        config.load(overrides=["controller.C=[0,0,-1,0,0,0]"])


def test_unknown_key_is_an_error():
    """A misspelt key is refused, not ignored."""
    with pytest.raises(ConfigError, match=r"controller\.stiffnes: unknown key"):
        config.load(overrides=["controller.stiffnes=3"])


def test_wrong_type_is_an_error():
    """A string where a number belongs names the path."""
    with pytest.raises(ConfigError, match=r"loop\.rate_hz"):
        config.load(overrides=["loop.rate_hz=fast"])


def test_wrong_length_is_an_error():
    """A 5-vector for a per-axis parameter is refused with the expected length."""
    with pytest.raises(ConfigError, match=r"controller\.K: must have 6 values"):
        config.load(overrides=["controller.K=[1,2,3,4,5]"])


def test_override_sets_nested_value():
    """--set controller.K=[...] replaces the vector."""
    cfg = config.load(overrides=["controller.K=[1,2,3,4,5,6]"])
    assert cfg.controller.K == [1, 2, 3, 4, 5, 6]


def test_unknown_experiment_lists_presets():
    """An unknown experiment name lists the presets that do exist."""
    with pytest.raises(ConfigError, match="presets:"):
        config.load("no_such_experiment")


def test_gravity_presets():
    """The 'micro' preset is 1e-6 g; custom takes the given value."""
    cfg = config.load()
    assert cfg.controller.gravity.g_m_s2 == pytest.approx(9.80665e-6)
    cfg = config.load(overrides=["controller.gravity={preset: custom, custom_m_s2: 0.01}"])
    assert cfg.controller.gravity.g_m_s2 == 0.01


def test_yaml_syntax_error_is_config_error(tmp_path):
    """A broken YAML file is a ConfigError naming the file, not a traceback."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        config.load(base=bad)


# --------------------------------------------------------------------------- ranges


def _numeric_leaves(data: dict, path: tuple = ()) -> list[tuple]:
    """YAML paths of every number in a config dump, vector elements included."""
    out: list[tuple] = []
    for k, v in data.items():
        p = (*path, k)
        if isinstance(v, dict):
            out += _numeric_leaves(v, p)
        elif isinstance(v, list):
            out += [(*p, i) for i, x in enumerate(v) if isinstance(x, int | float)]
        elif isinstance(v, int | float) and not isinstance(v, bool):
            out.append(p)
    return out


def _with_optionals() -> dict:
    """A config dump where every optional number (pulse, null fields) has a value."""
    return config.with_values(
        config.load(),
        {
            "experiment.pulse": {},
            "arm.ik.velocity_lead_s": 0.01,
            "surface.damping_Ns_m": 10.0,
            "controller.compensation.payload_mass_kg": 1.0,
            "controller.compensation.payload_com_S_m": [0.0, 0.0, -0.1],
            "controller.delay_compensation.delay_s": 0.01,
            "hardware.netft.counts_per_force": 1e6,
            "hardware.netft.counts_per_torque": 1e6,
        },
    ).model_dump(mode="json")


NUMERIC_PATHS = _numeric_leaves(_with_optionals())


def test_every_number_has_a_physical_range():
    """Every number in the configuration has a lower and an upper bound."""
    assert len(NUMERIC_PATHS) > 150
    unbounded = [config.format_path(p) for p in NUMERIC_PATHS if None in config.range_of(p)]
    assert unbounded == []


@pytest.mark.parametrize("text", [".nan", ".inf", "-.inf"])
def test_every_float_refuses_nan_and_infinity(text):
    """NaN and +/-inf are refused for every number, naming its YAML path."""
    data = _with_optionals()
    for p in NUMERIC_PATHS:
        keys, value = config.parse_override(f"{config.format_path(p)}={text}")
        with pytest.raises(ConfigError) as err:
            config.validate(config.apply_override(data, keys, value))
        assert f"{config.format_path(p)}: " in str(err.value)


def test_infinite_workspace_names_the_path_and_range():
    """The flange box cannot be disabled with infinities (it used to pass silently)."""
    with pytest.raises(ConfigError) as err:
        config.load("velocity_profile", ["arm.workspace.max_m=[.inf,.inf,.inf]"])
    assert "arm.workspace.max_m[0]: must be finite, got inf (allowed: -10 to 10)" in str(err.value)


def test_tiny_virtual_mass_is_refused():
    """m = 1e-300 (it killed the engine) is below the virtual mass range."""
    with pytest.raises(ConfigError, match=r"controller\.m\[3\]: must be >= 0\.001"):
        config.load(overrides=["controller.m[3]=1e-300"])


def test_negative_seed_is_refused():
    """sensor.seed=-1 is refused at load, not by numpy at the first sample."""
    with pytest.raises(ConfigError, match=r"sensor\.seed: must be >= 0"):
        config.load(overrides=["sensor.seed=-1"])


def test_sensor_resolution_and_noise_within_range():
    """A resolution or noise larger than the measurement range is refused."""
    with pytest.raises(ConfigError, match=r"resolution\[2\] must be <= range\[2\]"):
        config.load(overrides=["sensor.range[2]=0.01"])


def test_experiment_name_is_a_file_name():
    """experiment.name names the log file, so a path in it is refused."""
    with pytest.raises(ConfigError, match=r"experiment\.name: must match"):
        config.load(overrides=["experiment.name=../../etc/x"])


def test_quoting_hint_for_yaml_booleans():
    """mode: off (a YAML boolean) gets a hint to quote it."""
    with pytest.raises(ConfigError, match="quote it"):
        config.load(overrides=["controller.delay_compensation.mode=off"])


def test_error_list_is_bounded():
    """Hundreds of unknown keys give at most MAX_ERROR_LINES lines and a count."""
    data = {f"k{i}": i for i in range(500)}
    with pytest.raises(ConfigError) as err:
        config.validate(data)
    text = str(err.value)
    assert text.count("unknown key") == config.MAX_ERROR_LINES
    assert f"and {500 - config.MAX_ERROR_LINES} more" in text


# --------------------------------------------------------------------------- overrides


def test_indexed_override_names_the_element():
    """--set controller.C[2]=-1 names controller.C[2] and its range (not 'unknown key')."""
    with pytest.raises(ConfigError) as err:
        config.load(overrides=["controller.C[2]=-1"])
    assert "controller.C[2]: must be >= 0.0, got -1 (allowed: 0 to 1e+06)" in str(err.value)


def test_indexed_override_sets_one_element():
    """--set controller.C[2]=0.5 changes that element only."""
    cfg = config.load(overrides=["controller.C=[1,1,1,1,1,1]", "controller.C[2]=0.5"])
    assert cfg.controller.C == [1, 1, 0.5, 1, 1, 1]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("controller.C[6]=1", r"controller\.C has 6 values \(index 0 to 5\)"),
        ("loop.rate_hz[0]=1", r"loop\.rate_hz is not a vector"),
        ("controller.compensation.payload_com_S_m[0]=1", "set the whole vector"),
        ("controller.C[x]=1", "is not a key"),
        ("controller..C=1", "is not a key"),
        ("=1", "empty key"),
        ("controller.K", "expected KEY=VALUE"),
        ("controller.K=[1,", "not valid YAML"),
    ],
)
def test_malformed_overrides_are_config_errors(text, message):
    """Malformed --set keys and values are clear ConfigErrors."""
    with pytest.raises(ConfigError, match=message):
        config.load(overrides=[text])


@pytest.mark.parametrize("host", ["::", "127.1", "0.0.0.0", "fe80::1", "lab-pc.local"])
def test_host_values_are_taken_as_strings(host):
    """Bind addresses given as values (not YAML) load as they are."""
    assert config.load(values={"console.host": host}).console.host == host


@pytest.mark.parametrize("host", ["not a host", "-bad-", "a..b", ""])
def test_bad_host_is_refused(host):
    """A console host that is neither an IP address nor a host name is refused."""
    with pytest.raises(ConfigError, match=r"console\.host"):
        config.load(values={"console.host": host})


@pytest.mark.parametrize("host", ["::", "127.1"])
def test_cli_serve_host_is_not_parsed_as_yaml(host, monkeypatch):
    """`mgemu serve --host ::` and `--host 127.1` reach serve() as those strings."""
    from app import cli
    from app.ui import serve as serve_mod

    seen = {}

    def fake_serve(cfg, token, log_dir, **_options):
        seen["host"] = cfg.console.host
        return 0

    monkeypatch.setattr(serve_mod, "serve", fake_serve)
    assert cli.main(["serve", "--host", host, "--port", "0"]) == 0
    assert seen["host"] == host


def test_cli_infinite_workspace_exits_2(capsys):
    """`mgemu run velocity_profile --set arm.workspace.max_m=[.inf,...]` exits 2 naming the path."""
    from app import cli

    rc = cli.main(
        ["run", "velocity_profile", "--no-log", "--set", "arm.workspace.max_m=[.inf,.inf,.inf]"]
    )
    assert rc == 2
    assert "arm.workspace.max_m[0]: must be finite" in capsys.readouterr().err


# --------------------------------------------------------------------------- frozen


def test_config_is_frozen():
    """Assigning to a loaded config is refused; with_values makes a validated copy."""
    cfg = config.load()
    with pytest.raises(ValidationError, match="frozen"):
        cfg.loop.pacing = "free"  # type: ignore[misc]
    free = config.with_values(cfg, {"loop.pacing": "free", "controller.C[2]": 0.5})
    assert (free.loop.pacing, free.controller.C[2]) == ("free", 0.5)
    assert (cfg.loop.pacing, cfg.controller.C[2]) == ("realtime", 0.0)
    with pytest.raises(ConfigError, match=r"controller\.C\[2\]"):
        config.with_values(cfg, {"controller.C[2]": -1.0})


def test_apply_override_does_not_change_its_input():
    """apply_override copies along the path; the original mapping is unchanged."""
    data = config.load().model_dump(mode="json")
    before = [*data["controller"]["C"]]
    config.apply_override(data, ["controller", "C", 1], 3.0)
    assert data["controller"]["C"] == before


def test_mujoco_refusal_is_a_config_error():
    """Should a config the checks accept still not compile, MuJoCo's reason is a ConfigError."""
    import mujoco

    from app.model.mjcf import compile_spec

    spec = mujoco.MjSpec.from_string(
        '<mujoco><worldbody><body><freejoint/><inertial pos="0 0 0" mass="1" '
        'diaginertia="10 0.1 0.1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ConfigError, match="test model built from this config does not compile"):
        compile_spec(spec, "test model")


def test_reference_inertia_must_be_a_rigid_body():
    """m[3:6] violating the triangle inequality is refused (the reference world can't weld
    it), unless the run has no reference world."""
    with pytest.raises(
        ConfigError, match=r"controller\.m\[3\] = 10000 is more than m\[4\] \+ m\[5\]"
    ):
        config.load(overrides=["controller.m[3]=10000"])
    assert config.load(overrides=["controller.m[3]=10000", "experiment.reference=false"])


def test_mount_length_zero_or_at_least_a_millimetre():
    """A mount shorter than 1 mm (MuJoCo cannot build it) is refused; 0 means none."""
    with pytest.raises(ConfigError, match=r"robot\.mount_length_m: must be 0 or >= 0\.001"):
        config.load(overrides=["robot.mount_length_m=1.0e-12"])
    assert config.load(overrides=["robot.mount_length_m=0"]).robot.mount_length_m == 0
