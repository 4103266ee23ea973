"""The database driver behind an RDB storage URL, checked before Optuna opens it.

Optuna's ``RDBStorage`` turns a missing DB-API module into a long SQLAlchemy traceback ending in "Failed to import DB
access module". :func:`check_rdb_driver` loads the URL's SQLAlchemy dialect and its driver first and turns either
failure into one :class:`~sb3_trustcomm.config.ConfigError` line that names the URL, the module and how to install it
(PostgreSQL: the ``postgres`` extra, psycopg 3, which is SQLAlchemy 2's default driver for ``postgresql://``).
"""

from __future__ import annotations

from sb3_trustcomm.config import ConfigError

__all__ = ["INSTALL_HINTS", "check_rdb_driver"]

#: pip line per SQLAlchemy driver name (the part after ``+`` in ``dialect+driver://``, or the dialect's default)
INSTALL_HINTS = {
    "psycopg": 'pip install "sb3-trustcomm[postgres]" (psycopg 3)',
    "psycopg2": "pip install psycopg2-binary (or use postgresql+psycopg:// with the postgres extra)",
    "pg8000": "pip install pg8000",
    "asyncpg": "use a synchronous driver: postgresql+psycopg:// with the postgres extra",
    "mysqldb": "pip install mysqlclient",
    "pymysql": "pip install pymysql",
}


def check_rdb_driver(url: str) -> None:
    """Raise one clear :class:`ConfigError` if ``url``'s dialect or DB-API driver cannot be imported; else return.

    :param url: an SQLAlchemy URL such as ``postgresql://user@host:5432/db`` (the password is never printed)
    :raises ConfigError: the URL does not parse, names an unknown dialect, or its driver module is not installed
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        parsed = make_url(url)
    except ArgumentError as exc:
        raise ConfigError(f"storage {url!r}: not a database URL ({exc})") from None
    shown = parsed.render_as_string(hide_password=True)
    try:
        dialect = parsed.get_dialect()
    except NoSuchModuleError:
        raise ConfigError(f"storage {shown!r}: unknown database dialect {parsed.drivername!r}") from None
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        driver = dialect.driver
        hint = INSTALL_HINTS.get(driver, f"install the Python package that provides {driver!r}")
        missing = getattr(exc, "name", None) or driver
        raise ConfigError(
            f"storage {shown!r}: the {dialect.name} driver {driver!r} is not installed (no module {missing!r}); {hint}"
        ) from None
