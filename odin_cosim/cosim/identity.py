"""Which controller a run, a verification or a campaign verified: the one identity record.

:func:`controller_identity` is the record every result that says which
controller it judged carries (``metrics.json``'s ``controller`` for a user's
controller, ``verification.json``, ``campaign.json`` and the campaign store,
the reports and the Python API)::

    {"kind": "nmpc", "name": "NMPC-APF (odin-cosim)"}
    {"kind": "paper", "name": "NMPC-APF (published)"}
    {"kind": "python", "name": "blind:factory", "module": "blind", "factory": "factory",
     "file": "/abs/examples/controllers/blind.py", "sha256": "..."}
    {"kind": "fmu", "name": "ODIN_NMPC", "file": "/abs/ODIN_NMPC.fmu", "sha256": "...",
     "fmi_version": "2.0", "guid": "{...}"}          # FMI 3.0: "instantiation_token"

Ours are named by their mode (their settings are in the scenario); a user's
controller by its file's SHA-256, so that a result names the code it judged
even after the file changed.
"""

from __future__ import annotations

from odin_cosim.files import file_sha256, local_copy

__all__ = ["OUR_NAMES", "controller_identity", "identity_of_table", "describe_identity"]

OUR_NAMES = {"nmpc": "NMPC-APF (odin-cosim)", "paper": "NMPC-APF (published)"}
"""The names of our two controllers in the record."""


def _user_identity(spec) -> dict:
    path = local_copy(spec.file if spec.kind == "python" else spec.fmu)
    record = {"kind": spec.kind, "name": spec.name}
    if spec.kind == "python":
        record.update(module=spec.module, factory=spec.factory, file=str(spec.file))
    else:
        from odin_cosim.fmu.controller_fmu import controller_fmu_identity

        described = controller_fmu_identity(path)
        record.update(name=described.pop("model_name") or spec.name, file=str(spec.fmu))
        record.update(described)
    try:
        record["sha256"] = file_sha256(path)
    except OSError as exc:
        record["sha256"] = None
        record["note"] = f"the file cannot be read: {exc.strerror or exc}"
    return record


def controller_identity(scenario) -> dict:
    """The identity record of the controller of ``scenario`` (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        Its ``controller``: ``mode`` for ours, ``user`` for a user's.
    """
    cfg = scenario.controller
    if cfg.user is not None:
        return _user_identity(cfg.user)
    return {"kind": cfg.mode, "name": OUR_NAMES.get(cfg.mode, cfg.mode)}


def identity_of_table(table, source: str = "<controller table>") -> dict:
    """The identity record of the controller a ``[controller]`` table names (a verify config, a campaign configuration).

    A user's controller is found and checked on a trivial scenario (a bad one
    raises :class:`~odin_cosim.errors.ScenarioError`).
    """
    from odin_cosim.cosim.loading import scenario_from_dict
    from odin_cosim.scenario.user_controller import USER_CONTROLLER_KEYS

    table = dict(table or {})
    if not any(key in table for key in USER_CONTROLLER_KEYS):  # ours: named by the mode alone
        mode = table.get("mode", "nmpc")
        return {"kind": mode, "name": OUR_NAMES.get(mode, mode)}
    probe = scenario_from_dict({"name": "identity", "duration": 1.0, "path": {"waypoints": [[0, 0, 0], [1, 0, 0]]},
                                "controller": dict(table or {})}, source=source)
    return controller_identity(probe)


def describe_identity(record: dict | None) -> str:
    """One line of a record for a report: ``python blind:factory (blind.py, sha256 1a2b3c4d5e6f)``."""
    if not record:
        return "-"
    text = f"{record.get('kind')} {record.get('name')}"
    details = []
    if record.get("file"):
        details.append(str(record["file"]).rsplit("/", 1)[-1])
    token = record.get("guid") or record.get("instantiation_token")
    if token:
        details.append(f"{'GUID' if 'guid' in record else 'token'} {token}")
    if record.get("sha256"):
        details.append(f"sha256 {record['sha256'][:12]}")
    return text + (f" ({', '.join(details)})" if details else "")
