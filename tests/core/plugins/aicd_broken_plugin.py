"""A plug-in whose module cannot be imported (a missing optional dependency)."""

import aicd_no_such_vendor_library  # noqa: F401
