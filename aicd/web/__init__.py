"""``aicd web``: a live view of the daemon in the browser, a process of its own.

It is a client of the daemon's Unix socket (aicd.web.daemonlink) and an aiohttp server
(aicd.web.app) of a page that is packaged here (static/, uPlot vendored with its licence:
no CDN at run time). See docs/web.md.
"""
