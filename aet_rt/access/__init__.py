"""Who may talk to the daemon's local ports, and how much: private runtime directories, secret files, peer
credentials, and the guarded JSON-line server behind the operator interface and ``aet-hil``'s control port
(``docs/security.md#operator-and-control-ports``)."""

from aet_rt.access.errors import AccessError
from aet_rt.access.paths import private_dir, read_secret, runtime_dir

__all__ = ["AccessError", "private_dir", "read_secret", "runtime_dir"]
