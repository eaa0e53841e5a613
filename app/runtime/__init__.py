"""What runs the dashboard's computations, apart from any page.

* :mod:`.job`: :class:`~.job.Job`, what a computation is told about the work it does (its cancel token,
  whether its page still wants it, where its progress goes, whether it may use a child process);
* :mod:`.budget`: the seconds and counts a run may take, refused up front by name;
* :mod:`.fits`: the value of a key at which a computation fits, which a refusal offers;
* :mod:`.children`: heavy computations in child processes, bounded in CPU time and memory;
* :mod:`.cache`: the server-wide caches of results, shared by the sessions;
* :mod:`.runs`: a settings' run through the budget, the cache and a child;
* :mod:`.workers`: the threads a session computes in, its generations of work, and the watch on closed pages.

Nothing here imports Panel: the tests drive it without a server.
"""
