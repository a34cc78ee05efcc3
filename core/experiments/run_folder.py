"""A run folder (`--out` of `simulate` and `sweep`) belongs to one run: the first run to claim it, by its identity.

The claim is out/run.json, created exclusively (a hard link of a finished temporary file, which fails if the name
exists: two runs started at once cannot both win). A run whose identity is the claim's continues (a sweep resumes, a
simulate rewrites the same rows); another run refuses with one line naming the folder and the run it holds, unless
told to overwrite, which first removes the old run's outputs (only batbot's own names; nothing else in the folder).

The folder also keeps the fingerprints of the environments that computed its rows (out/environments.json, by
`env_hash`), so that a resume in another environment can say what changed (core/provenance.py).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from pathlib import Path

from ..atomic import write_text
from ..errors import InputError, OutputError

CLAIM = "run.json"
ENVIRONMENTS = "environments.json"
# everything a run of batbot writes into its folder (what --overwrite removes)
RUN_OUTPUTS = (CLAIM, "spec.json", ENVIRONMENTS, "results.parquet", "throws.parquet", "trials", "logs", "strobe")


def claim(out: Path, identity: dict, overwrite: bool = False) -> None:
    """Make `out` (created if need be) this run's, or check that it already is (`identity`: what names the run,
    JSON; its "command" and "name" are shown when another run finds it). InputError if the folder holds another run
    (or outputs of a run that claimed nothing: batbot before run.json), unless `overwrite`; OutputError if it cannot
    be created."""
    out = Path(out)
    text = json.dumps(identity, sort_keys=True, indent=2)
    try:  # (a caller of the library, not only the CLI, may name a folder that does not exist yet)
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(str(out), f"cannot be created ({exc.strerror or type(exc).__name__})") from exc
    if overwrite:
        clear_run(out)
    if not (out / CLAIM).exists():
        unclaimed = [name for name in RUN_OUTPUTS[1:] if (out / name).exists()]
        if unclaimed:
            raise InputError("--out", f"{str(out)!r} holds the outputs of an earlier run ({', '.join(unclaimed)}) "
                                      "that named no run; choose another --out, or give --overwrite to replace them")
    if _create_exclusive(out / CLAIM, text):
        return
    held, mine = _read_claim(out / CLAIM), json.loads(text)
    if held != mine:
        raise InputError("--out", f"{str(out)!r} holds another run ({_describe(held)}; {_differences(held, mine)}); "
                                  "choose another --out, or give --overwrite to replace that run")


def clear_run(out: Path) -> None:
    """Remove a run's outputs from `out` (RUN_OUTPUTS only)."""
    for name in RUN_OUTPUTS:
        path = out / name
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
        except OSError as exc:
            raise OutputError(str(path), f"cannot be removed for --overwrite ({exc.strerror or exc})") from exc


def _create_exclusive(path: Path, text: str) -> bool:
    """Write `text` to `path` if no file has that name, atomically and exclusively: True if this call created it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        except OSError:  # a file system without hard links: an exclusive create, then the text
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                return False
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
        return True
    except OSError as exc:
        raise OutputError(str(path), f"cannot be written ({exc.strerror or type(exc).__name__})") from exc
    finally:
        tmp.unlink(missing_ok=True)


def _read_claim(path: Path) -> dict:
    try:
        held = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(str(path), f"is not a readable run claim ({type(exc).__name__}); give --overwrite to "
                                    "replace the run in its folder") from None
    return held if isinstance(held, dict) else {"command": "unknown"}


def _describe(identity: dict) -> str:
    """'sweep "paper"', 'simulate of 20 throws, seed 0'."""
    command = str(identity.get("command", "unknown"))
    if command == "sweep":
        return f"sweep {identity.get('name', '?')!r}"
    if command == "simulate":
        return f"simulate of {identity.get('n', '?')} throws, seed {identity.get('seed', '?')}, config " \
               f"{identity.get('config_hash', '?')}"
    return command


def _flat(value, prefix: str = "") -> dict[str, object]:
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in _flat(item, f"{prefix}{key}.").items()}
    return {prefix.rstrip("."): value}


def _differences(held: dict, mine: dict, most: int = 3) -> str:
    """The first fields in which two run identities differ: 'spec.throws.n 2 there, 3 here'."""
    a, b = _flat(held), _flat(mine)
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    shown = [f"{k} {a.get(k)!r} there, {b.get(k)!r} here" for k in keys[:most]]
    return ", ".join(shown) + (f" and {len(keys) - most} more" if len(keys) > most else "")


def recorded_environments(out: Path) -> dict[str, dict]:
    """{env hash: fingerprint} of the environments that computed the folder's rows ({} if none is recorded)."""
    try:
        held = json.loads((Path(out) / ENVIRONMENTS).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return held if isinstance(held, dict) else {}


def record_environments(out: Path, environments: dict[str, dict]) -> None:
    """Add `environments` ({env hash: fingerprint}) to the folder's record, atomically."""
    known = recorded_environments(out)
    if all(h in known for h in environments):
        return
    write_text(Path(out) / ENVIRONMENTS, json.dumps({**known, **environments}, sort_keys=True, indent=2))
