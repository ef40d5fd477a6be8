"""The pickle-free agent format: what an agent is on disk (manifest, hashes, weights, provenance).

The bottom of :mod:`agents`: it imports no other ``agents`` module.  See
:mod:`agents.format.manifest` for the files and their checks.
"""

from agents.format.files import AgentFileError, atomic_write, sha256
from agents.format.manifest import (
    ALGO_CLASSES,
    BASE_DIR,
    CONTROLLER_OF,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST_FILE,
    META_FILE,
    POLICY_FILE,
    READ_VERSIONS,
    REFERENCE_FILE,
    SB3_MODEL_FILE,
    SB3_VECNORM_FILE,
    TRAINED_DIR,
    VECNORM_FILE,
    policy_class,
    read_manifest,
    read_meta,
    records,
    resolve_agent_dir,
    save_agent,
    versions,
    write_agent,
)
from agents.format.weights import build_policy, read_normalization

__all__ = [
    "AgentFileError", "atomic_write", "sha256", "ALGO_CLASSES", "BASE_DIR", "CONTROLLER_OF", "FORMAT",
    "FORMAT_VERSION", "READ_VERSIONS", "MANIFEST_FILE", "META_FILE", "POLICY_FILE", "REFERENCE_FILE",
    "SB3_MODEL_FILE", "SB3_VECNORM_FILE", "TRAINED_DIR", "VECNORM_FILE", "policy_class", "read_manifest", "read_meta",
    "records", "resolve_agent_dir", "save_agent", "versions", "write_agent", "build_policy", "read_normalization",
]  # fmt: skip
