"""Model files for the local back-end: names -> file, sha256, where they live (models/).

`resolve_model` finds a model by manifest name (or a .gguf path with a ``.sha256`` sidecar),
verifies its checksum and returns its path; anything wrong is a
:class:`ModelFileError`, which makes the back-end unavailable rather than loading a bad file.
A manifest entry's file is looked for in the search dirs first (a GGUF copied to
/var/lib/framewright/models, or delivered there in a signed `model` bundle), then in the Python
package that ships it. Models delivered by bundle are listed in ``delivered.yaml`` in the first
search dir, merged over the packaged manifest by :func:`load_manifest`.
"""

from __future__ import annotations

import hashlib
import importlib
import os
from dataclasses import dataclass
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from appliance.agents.base import BackendUnavailableError
from appliance.configfile import DATA_DIR, validate_file

SHA256 = r"^[0-9a-f]{64}$"
_verified: dict[tuple[str, int, int], str] = {}


class ModelFileError(BackendUnavailableError):
    """A model file is unknown, missing, or fails its checksum."""


class ModelEntry(BaseModel):
    """One model file of the manifest."""

    model_config = ConfigDict(extra="forbid")

    file: str = Field(..., min_length=1, description="file name (or absolute path)")
    sha256: str = Field(..., pattern=SHA256, description="lower-case hex sha256 of the file")
    package: str | None = Field(None, description="Python package whose assemble() writes it")
    mmproj: str | None = Field(None, description="manifest name of the vision projector")
    description: str = Field("", max_length=200)


class ModelManifest(BaseModel):
    """models/manifest.yaml."""

    model_config = ConfigDict(extra="forbid")

    search_dirs: list[str] = Field(default_factory=list, description="folders searched in order "
                                   "(a relative one: beside the manifest file)")
    models: dict[str, ModelEntry] = Field(default_factory=dict)


@dataclass(frozen=True)
class ResolvedModel:
    """A verified model file and, when it has one, its verified vision projector."""

    name: str
    path: Path
    sha256: str
    mmproj: Path | None = None


def manifest_path() -> Path:
    """$FRAMEWRIGHT_MODELS, else the packaged models/manifest.yaml."""
    env = os.environ.get("FRAMEWRIGHT_MODELS")
    return Path(env) if env else DATA_DIR / "models" / "manifest.yaml"


DELIVERED = "delivered.yaml"


def load_manifest(path: Path | None = None, delivered: bool = True) -> ModelManifest:
    """Read and validate the manifest (a ConfigError names file, line and key), with the
    models delivered by bundle (``delivered.yaml`` in a search dir) merged over it."""
    path = path or manifest_path()
    manifest = validate_file(ModelManifest, path)
    manifest.search_dirs = [d if d.startswith("~") or Path(d).is_absolute()
                            else str(path.parent / d) for d in manifest.search_dirs]
    if not delivered:
        return manifest
    for folder in manifest.search_dirs:
        extra = Path(folder).expanduser() / DELIVERED
        if extra.is_file():
            more = validate_file(ModelManifest, extra)
            for name, entry in more.models.items():  # delivered files live beside the list
                manifest.models[name] = entry.model_copy(
                    update={"file": str(extra.parent / Path(entry.file).name), "package": None})
    return manifest


def sha256_file(path: Path) -> str:
    """The sha256 of a file, cached by (path, size, mtime) so large models hash once."""
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _verified:
        digest = hashlib.sha256()
        with path.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
        _verified[key] = digest.hexdigest()
    return _verified[key]


def verify(path: Path, expected: str) -> Path:
    """`path` if it exists and has the expected sha256."""
    if not path.is_file():
        raise ModelFileError(f"model file {path} is missing")
    actual = sha256_file(path)
    if actual != expected.lower():
        raise ModelFileError(f"model file {path}: sha256 {actual[:12]}... is not the "
                             f"expected {expected[:12]}...")
    return path


def candidates(entry: ModelEntry, manifest: ModelManifest) -> list[Path]:
    """Where an entry's file is looked for, in order (an absolute `file:` is the only place)."""
    file = Path(entry.file).expanduser()
    return [file] if file.is_absolute() else [
        Path(d).expanduser() / file for d in manifest.search_dirs]


def locate(name: str, entry: ModelEntry, manifest: ModelManifest) -> tuple[Path, str]:
    """The entry's file and where it was found: the search dirs first, then its package."""
    places = candidates(entry, manifest)
    for path in places:
        if path.is_file():
            return path, "search dir"
    where = ", ".join(str(p) for p in places) or "(no search_dirs)"
    if not entry.package:
        raise ModelFileError(f"model {name}: {entry.file} not found in {where}")
    try:
        module = importlib.import_module(entry.package)
    except ImportError:
        raise ModelFileError(f"model {name}: {entry.file} not found in {where}, and package "
                             f"{entry.package} is not installed "
                             f"(pip install {entry.package.replace('_', '-')})") from None
    try:
        return Path(module.assemble()), f"package {entry.package}"
    except (OSError, ValueError) as exc:
        raise ModelFileError(f"model {name}: {entry.package}.assemble() failed: {exc}") from None


def resolve_model(name_or_path: str, manifest: ModelManifest | None = None,
                  mmproj: str | None = None,
                  suffixes: tuple[str, ...] = (".gguf",)) -> ResolvedModel:
    """Find and verify a model (and its projector) by manifest name or checksummed path."""
    if manifest is None:
        manifest = load_manifest()
    if name_or_path in manifest.models:
        entry = manifest.models[name_or_path]
        path = verify(locate(name_or_path, entry, manifest)[0], entry.sha256)
        sha, projector_name = entry.sha256, mmproj or entry.mmproj
    else:
        path = Path(name_or_path).expanduser()
        if path.suffix not in suffixes:
            known = ", ".join(sorted(manifest.models)) or "none"
            raise ModelFileError(f"unknown model {name_or_path!r} (manifest has: {known})")
        sidecar = path.with_name(path.name + ".sha256")
        try:
            sha = sidecar.read_text(encoding="utf-8").split()[0].lower()
        except (OSError, IndexError):
            raise ModelFileError(f"{path}: no checksum (add it to the manifest or write "
                                 f"{sidecar.name})") from None
        path = verify(path, sha)
        projector_name = mmproj
    projector = None
    if projector_name:
        projector = resolve_model(projector_name, manifest).path
    return ResolvedModel(name=name_or_path, path=path, sha256=sha, mmproj=projector)


def model_rows(manifest: ModelManifest, check: bool = False) -> list[dict[str, object]]:
    """One row per manifest entry: name, file, sha256, size, kind (vision, text, projector or onnx),
    where it was found, and (with `check`) whether its sha256 matches; never raises."""
    projectors = {e.mmproj for e in manifest.models.values() if e.mmproj}
    rows: list[dict[str, object]] = []
    for name, entry in manifest.models.items():
        kind = ("onnx" if entry.file.endswith(".onnx") else "projector" if name in projectors
                else "vision" if entry.mmproj else "text")
        row: dict[str, object] = {"name": name, "file": entry.file, "sha256": entry.sha256,
                                  "size": None, "kind": kind, "found": None, "status": "ok"}
        try:
            path, where = locate(name, entry, manifest)
            row.update(file=str(path), found=where, size=path.stat().st_size)
            if check:
                verify(path, entry.sha256)
            if entry.mmproj and entry.mmproj not in manifest.models:
                raise ModelFileError(f"model {name}: its projector {entry.mmproj!r} is not in "
                                     "the manifest")
        except (ModelFileError, OSError) as exc:
            row["status"] = str(exc)
        rows.append(row)
    return rows


def _staged_dir(models_dir: Path, bundle_sha256: str) -> Path:
    return models_dir / ".staged" / bundle_sha256[:16]


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(data)
    tmp.replace(path)


def stage_files(models_dir: Path, bundle_sha256: str,
                files: list[tuple[str, str, bytes]]) -> Path:
    """Hold a model bundle's files (name, sha256, bytes; the model first, then its projector)
    in ``<models_dir>/.staged/`` until the crew accepts it; nothing loads them from there."""
    import json

    folder = _staged_dir(models_dir, bundle_sha256)
    folder.mkdir(parents=True, exist_ok=True)
    for name, _, data in files:
        _write_atomic(folder / name, data)
    _write_atomic(folder / "files.json",
                  json.dumps([{"file": n, "sha256": s} for n, s, _ in files]).encode())
    return folder


def deliver_staged(models_dir: Path, bundle_sha256: str) -> str:
    """Move an accepted bundle's files into ``models_dir`` and list them in its delivered.yaml
    (re-checking every sha256 first); returns the model's manifest name (its file's stem)."""
    import json

    import yaml

    from appliance.errors import BadInputError

    folder = _staged_dir(models_dir, bundle_sha256)
    try:
        files = json.loads((folder / "files.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BadInputError(folder, f"no staged model files ({exc})") from None
    for f in files:
        try:
            verify(folder / f["file"], f["sha256"])
        except ModelFileError as exc:
            raise BadInputError(folder, str(exc)) from None
    listing = models_dir / DELIVERED
    known = yaml.safe_load(listing.read_text(encoding="utf-8")) if listing.is_file() else None
    models = dict((known or {}).get("models") or {})
    names = [Path(f["file"]).stem for f in files]
    for i, f in enumerate(files):
        (folder / f["file"]).replace(models_dir / f["file"])
        models[names[i]] = {"file": f["file"], "sha256": f["sha256"],
                            "description": "delivered in a signed model bundle"}
        if i == 0 and len(files) > 1:
            models[names[0]]["mmproj"] = names[1]
    ModelManifest.model_validate({"models": models})  # never write a list load_manifest refuses
    _write_atomic(listing, yaml.safe_dump({"models": models}, sort_keys=True).encode())
    (folder / "files.json").unlink()
    folder.rmdir()
    return names[0]
