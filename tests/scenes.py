"""The test suite's scenes as config data, and config dicts as TOML text, for tests that write
config files (every test module can import this: pyproject's pytest ``pythonpath``)."""
import json

#: The study parameters of docs/model.md (dimensionless), unloading fast so runs are short.
STUDY_PARAMETERS = {"units": "dimensionless", "k": 0.0774, "zeta": 0.0317, "v0": 9.168e-4,
                    "alpha": 0.531, "preload": -6.547, "rate": -3.0}
STUDY_PROTOCOL = {"vibration_on": 5.0, "unloading_start": 20.0}
#: The reference rig through its preset, with the rig's 60 s vibration dwell.
RIG_PARAMETERS = {"units": "physical", "preset": "reference_rig"}
RIG_PROTOCOL = {"vibration_on_s": 0.0, "unloading_start_s": 60.0}


def config_text(data: dict) -> str:
    """A config dict as TOML text (sections of scalars, lists and inline tables)."""
    def value(v):
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return json.dumps(v)
    return "".join(f"[{section}]\n" + "".join(f"{k} = {value(v)}\n" for k, v in table.items())
                   + "\n" for section, table in data.items())


def study_toml(grid: dict, *, rate: float = -1.0, vibration_on: float = 5.0,
               unloading_start: float = 20.0, **sections: dict) -> str:
    """TOML text of a dimensionless config on the study parameters unloading at ``rate``,
    with the protocol's times, the ``grid`` table and further sections (name=dict)."""
    return config_text({"parameters": {**STUDY_PARAMETERS, "rate": rate},
                        "protocol": {"vibration_on": vibration_on,
                                     "unloading_start": unloading_start},
                        "grid": grid, **sections})
