"""A CPU team's chunk: K substeps of one member's share, a spin barrier between substeps.

A team of M CPU threads (``warpflow.stepper.CpuTeam``) advances one scene:
each thread launches :func:`make_team_chunk_kernel`'s kernel with ``dim = 1``
(Warp runs a CPU launch on the calling thread, and its ctypes call releases
the GIL, so the M launches run at once).  The kernel runs the chunk's
substeps over the member's share of the particles itself, in step with the
other members: substep k + 1 gathers over every member's writes of substep k
(the double-buffered state), and the writes a member makes in substep k + 1
never touch what another still reads of substep k (a barrier after each
substep; in one scene, a wait for the others' substep k only before the
member's particles that the others read, see :func:`make_team_chunk_kernel`).
The result is bit-identical to one thread: each particle's substep is the
same function of the same state.

Warp's own CPU atomics are plain read-modify-writes (one thread runs a CPU
launch), so the barrier, the hand-over of chunks and the team's shared
counters (the flags, the collision-event counter) are native C++ snippets
with the compiler's ``__atomic`` builtins: a release store of a member's
arrival, acquire loads of the others', so a member reads the others' writes
of the previous substep.  They are built only into the team's CPU kernels;
the CUDA branches keep the snippets valid device code (CUDA atomics; the
barrier and the hand-over are CPU-only constructs, never launched there).

The barrier: one 64-byte line per member in ``arrive`` (int64, element
``member * STRIDE``), holding the number of barriers the member has passed
since the team was made.  Every member passes the same number in a chunk, so
at a chunk's start all lines hold the same value and each member starts from
its own (no reset between chunks).  A waiting member backs off: it spins with
a pause instruction (:data:`SPINS`, a few microseconds: the wait of a quiet
machine, the members' imbalance), then gives the core away between checks
with ``yield_fn`` (the OS's ``sched_yield``; :data:`YIELDS` of them last
about a millisecond on a quiet machine), then sleeps :data:`SLEEP_US` between
checks with ``sleep_fn`` (``usleep``), so that on a loaded machine the core
of a member whose partner was descheduled can run the partner (0 for either:
that stage is skipped).  A sleep any earlier costs a quiet machine dearly: a
member that sleeps through its partner's arrival makes the partner wait in
turn.

The hand-over (``control``, int64): line 0 holds the chunk (its number,
substeps, parity, chunk length), written by :func:`post_chunk`, and the
number of the last chunk member 0 ran (:data:`DONE`); line m the state of
member m >= 1 and the number of its last chunk (a launch that finds it
already ran the posted chunk returns at once, so a spare wake-up of its
thread is harmless).  A member other than 0 does not return after its
chunk: it parks (:data:`PARKED`) and waits, spinning then yielding, for the
next chunk, which :func:`post_chunk` hands it by a compare-and-swap to
:data:`CLAIMED`; a member that waited :data:`PARK_YIELDS` yields in vain
swaps itself to :data:`LEFT` and returns (its thread then blocks in Python
until it is launched again), so that between chunks no thread of the team
is woken by the OS (tens of microseconds on a virtual machine) unless the
host kept it waiting.  :func:`recall_members` sends parked members home
(before their structs change).
"""

import warp as wp

from .layout import make_buffer_pick, make_slot_index

#: int64 elements between two members' lines (one 64-byte cache line each)
STRIDE = 8

#: a waiting member's back-off: checks with a pause instruction, then with a yield of the core, then
#: with a sleep of SLEEP_US microseconds
SPINS = 256
YIELDS = 2048
SLEEP_US = 50
#: a parked member's yields before it returns to its thread
PARK_YIELDS = 4096

#: in control's line 0 (after the chunk's number, substeps, parity, length): the last chunk member 0 ran
DONE = 4

#: a member's state in ``control`` (member 0 is always the caller's and has none); STARTING: its thread
#: was told to launch it (set by the host)
LEFT, PARKED, CLAIMED, RUNNING, RECALLED, STARTING = 0, 1, 2, 3, 4, 5

_PAUSE = """
#if defined(__x86_64__) || defined(_M_X64) || defined(__i386__)
                __builtin_ia32_pause();
#elif defined(__aarch64__) || defined(__arm__)
                __asm__ __volatile__("yield");
#endif
"""


def _native(text: str) -> str:
    for name, value in (("PAUSE;", _PAUSE), ("STRIDE", STRIDE), ("SPINS", SPINS), ("PARK_YIELDS", PARK_YIELDS),
                        ("YIELDS", YIELDS), ("SLEEP_US", SLEEP_US), ("LEFT", LEFT), ("PARKED", PARKED),
                        ("CLAIMED", CLAIMED), ("RUNNING", RUNNING), ("RECALLED", RECALLED)):
        text = text.replace(name, str(value))
    return text


_PUBLISH = _native("""
#if !defined(__CUDA_ARCH__)
    __atomic_store_n((long long*)arrive.data + STRIDE * member, epoch, __ATOMIC_RELEASE);
#endif
""")

_WAIT = _native("""
#if defined(__CUDA_ARCH__)
    return 0;
#else
    long long* lines = (long long*)arrive.data;
    int32_t waits = 0;
    for (int32_t other = 0; other < members; ++other) {
        while (__atomic_load_n(lines + STRIDE * other, __ATOMIC_ACQUIRE) < epoch) {
            if (waits <= SPINS + YIELDS) {
                ++waits;
            }
            if (waits > SPINS + YIELDS && sleep_fn != 0) {
                typedef int32_t (*sleep_t)(uint32_t);
                ((sleep_t)sleep_fn)(SLEEP_US);
            } else if (waits > SPINS && yield_fn != 0) {
                typedef int32_t (*yield_t)(void);
                ((yield_t)yield_fn)();
            } else {
                PAUSE;
            }
        }
    }
    return waits;
#endif
""")

_PARK = _native("""
#if defined(__CUDA_ARCH__)
    return LEFT;
#else
    long long* state = (long long*)control.data + STRIDE * member;
    __atomic_store_n(state, (long long)PARKED, __ATOMIC_RELEASE);
    int32_t waits = 0;
    while (true) {
        long long now = __atomic_load_n(state, __ATOMIC_ACQUIRE);
        if (now != PARKED) {
            return (int32_t)now;
        }
        ++waits;
        if (waits > SPINS + PARK_YIELDS) {
            long long expected = PARKED;
            if (__atomic_compare_exchange_n(state, &expected, (long long)LEFT, false, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE)) {
                return LEFT;
            }
            return (int32_t)expected;
        }
        if (waits > SPINS && yield_fn != 0) {
            typedef int32_t (*yield_t)(void);
            ((yield_t)yield_fn)();
        } else {
            PAUSE;
        }
    }
#endif
""")

_SET_STATE = _native("""
#if !defined(__CUDA_ARCH__)
    __atomic_store_n((long long*)control.data + STRIDE * member, (long long)value, __ATOMIC_RELEASE);
#endif
""")

_HAND = _native("""
#if defined(__CUDA_ARCH__)
    return 0;
#else
    long long* state = (long long*)control.data + STRIDE * member;
    long long now;
    while ((now = __atomic_load_n(state, __ATOMIC_ACQUIRE)) == RUNNING) {
        PAUSE;  // a member that has just passed the last barrier parks at once
    }
    long long expected = PARKED;
    return __atomic_compare_exchange_n(state, &expected, (long long)value, false, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE) ? 1 : 0;
#endif
""")

_MARK = """
#if defined(__CUDA_ARCH__)
    a[index] = value;
#else
    __atomic_store_n(wp::address(a, index), value, __ATOMIC_RELAXED);
#endif
"""

_ADD = """
#if defined(__CUDA_ARCH__)
    return atomicAdd(wp::address(a, index), value);
#else
    return __atomic_fetch_add(wp::address(a, index), value, __ATOMIC_RELAXED);
#endif
"""

_MIN = """
#if defined(__CUDA_ARCH__)
    return atomicMin(wp::address(a, index), value);
#else
    int32_t* p = wp::address(a, index);
    int32_t old = __atomic_load_n(p, __ATOMIC_RELAXED);
    while (value < old && !__atomic_compare_exchange_n(p, &old, value, true, __ATOMIC_RELAXED, __ATOMIC_RELAXED)) {
    }
    return old;
#endif
"""

_CLOCK = """
#if defined(__CUDA_ARCH__)
    return (int64_t)clock64();
#elif defined(__x86_64__) || defined(_M_X64) || defined(__i386__)
    return (int64_t)__builtin_ia32_rdtsc();
#elif defined(__aarch64__)
    int64_t ticks;
    __asm__ __volatile__("mrs %0, cntvct_el0" : "=r"(ticks));
    return ticks;
#else
    return 0;
#endif
"""


@wp.func_native(_CLOCK)
def ticks() -> wp.int64:
    """A steady tick counter of the core (x86 TSC, AArch64 virtual counter; 0 elsewhere), for the team's balance."""
    ...


@wp.func_native(_PUBLISH)
def team_publish(arrive: wp.array(dtype=wp.int64), member: int, epoch: wp.int64):
    """Publish ``member``'s arrival number ``epoch`` (a release store: its writes before it are visible to
    a member that sees it)."""
    ...


@wp.func_native(_WAIT)
def team_wait(arrive: wp.array(dtype=wp.int64), member: int, members: int, epoch: wp.int64, yield_fn: wp.uint64,
              sleep_fn: wp.uint64) -> int:
    """Wait until every member's arrival number is at least ``epoch`` (acquire loads; returns the checks
    it waited, at most SPINS + YIELDS + 1)."""
    ...


@wp.func
def team_barrier(arrive: wp.array(dtype=wp.int64), member: int, members: int, epoch: wp.int64, yield_fn: wp.uint64,
                 sleep_fn: wp.uint64) -> int:
    """Publish ``member``'s arrival number ``epoch``, then wait until every member's is at least ``epoch``."""
    team_publish(arrive, member, epoch)
    return team_wait(arrive, member, members, epoch, yield_fn, sleep_fn)


@wp.func_native(_PARK)
def park(control: wp.array(dtype=wp.int64), member: int, yield_fn: wp.uint64) -> int:
    """Park ``member`` and wait for its next state: CLAIMED, RECALLED, or LEFT (it waited in vain)."""
    ...


@wp.func_native(_SET_STATE)
def set_state(control: wp.array(dtype=wp.int64), member: int, value: int):
    """Store ``member``'s state (release)."""
    ...


@wp.func_native(_HAND)
def hand(control: wp.array(dtype=wp.int64), member: int, value: int) -> int:
    """Swap a parked ``member`` to ``value`` (CLAIMED or RECALLED): 1 if it was parked, 0 if it has left."""
    ...


@wp.func_native(_MARK)
def shared_store(a: wp.array(dtype=wp.int32), index: int, value: int):
    """``a[index] = value``, a store that other CPU threads may make to the same element at once."""
    ...


@wp.func_native(_ADD)
def shared_add(a: wp.array(dtype=wp.int32), index: int, value: int) -> int:
    """``a[index] += value`` atomically across CPU threads; returns the old value."""
    ...


@wp.func_native(_MIN)
def shared_min(a: wp.array(dtype=wp.int32), index: int, value: int) -> int:
    """``a[index] = min(a[index], value)`` atomically across CPU threads; returns the old value."""
    ...


@wp.kernel(enable_backward=False)
def post_chunk(control: wp.array(dtype=wp.int64), members: int, count: int, parity: int, chunk_length: int,
               claimed: wp.array(dtype=wp.int32)):
    """Describe the next chunk in ``control`` and hand it to the parked members: ``claimed[m]`` = 1 for
    those that take it in their running kernel, 0 for those that left (their threads launch again)."""
    control[0] = control[0] + wp.int64(1)
    control[1] = wp.int64(count)
    control[2] = wp.int64(parity)
    control[3] = wp.int64(chunk_length)
    for m in range(1, members):
        claimed[m] = hand(control, m, CLAIMED)  # its release publishes the chunk above to member m


@wp.kernel(enable_backward=False)
def recall_members(control: wp.array(dtype=wp.int64), members: int):
    """Send the parked members back to their threads (before the structs of their launches change)."""
    for m in range(1, members):
        hand(control, m, RECALLED)


def make_team_chunk_kernel(types, block_substep, particle_substep, batched: bool):
    """The chunk kernel of one team member, around the fused substep's functions.

    Args:
        types: :func:`warpflow.kernels.substep.substep_types` of the precision.
        block_substep, particle_substep: the ``wp.func`` s of
            :func:`warpflow.kernels.substep.make_step_kernel` (built with
            ``team=True``: its shared counters are :func:`shared_add` and
            :func:`shared_min`), the substep of one block of the block table
            (batched ensembles) and of one particle (one scene).
        batched: the member's share is a range of blocks (an ensemble's
            blocks each lie in one scene), else a range of particles.

    Returns:
        The ``wp.kernel`` ``dem_team_chunk(buffer0, buffer1, lists,
        constants, fluid, records, scenes, edges, boundary, control, arrive,
        member, members, yield_fn, sleep_fn, busy)``, launched with ``dim =
        1`` by each member.  It runs the chunk of ``control`` (``count``
        substeps from ``buffer[parity]``; the result is in ``buffer[(parity +
        count) % 2]``) over the member's share ``[edges[member], edges[member
        + 1])`` (particles, or blocks when batched; possibly empty: it still
        takes part in the barriers), read at the chunk's start, so the host may
        move the edges between chunks; ``busy[member]`` gets the :func:`ticks`
        the member spent on its share (barrier waits excluded).  The chunk
        ends with a barrier: every member's chunk ends only once the whole
        chunk is written.  Member 0 then returns; the others park and run the
        next chunks they are handed, until they leave or are recalled.

        One scene: at the chunk's start the members mark in ``boundary`` (one
        int32 per particle) their particles that have a Verlet candidate in
        another member's share or are one of another's (the others read only
        those); then in each substep a member first updates its other
        particles (which only it reads: no wait), then waits for the others'
        previous substep, updates its boundary particles and publishes the
        substep.  A member may thus run ahead of a slower one by the time of
        its interior, so that a short delay of either (an interrupt, another
        process) costs no wait.  An ensemble: a barrier after each substep.
    """
    Buffers, Lists, Constants, Fluid, Records, Scenes = (
        types[k] for k in ("Buffers", "Lists", "Constants", "Fluid", "Records", "Scenes"))
    slot_at = make_slot_index(False)  # the team runs on the CPU: particle-major candidates
    pick = make_buffer_pick(Buffers)

    @wp.func
    def mark_boundary(start: int, end: int, lists: Lists, c: Constants, boundary: wp.array(dtype=wp.int32), partners: bool):
        """Without ``partners``: boundary[i] = whether i has a candidate outside [start, end); with it: mark
        those candidates too (the lists are symmetric but for rounding at the cutoff; this makes sure)."""
        for i in range(start, end):
            outside = int(0)
            for n in range(lists.candidate_count[i]):
                j = int(lists.candidates[slot_at(i, n, c.mobile_count, lists.capacity)])
                if j < c.mobile_count and (j < start or j >= end):
                    outside = 1
                    if partners:
                        shared_store(boundary, j, 1)
            if not partners:
                boundary[i] = outside

    @wp.kernel(enable_backward=False, module="unique", module_options={"optimization_level": 3})
    def dem_team_chunk(
        buffer0: Buffers,
        buffer1: Buffers,
        lists: Lists,
        c: Constants,
        fluid: Fluid,
        rec: Records,
        scenes: Scenes,
        edges: wp.array(dtype=wp.int32),
        boundary: wp.array(dtype=wp.int32),
        control: wp.array(dtype=wp.int64),
        arrive: wp.array(dtype=wp.int64),
        member: int,
        members: int,
        yield_fn: wp.uint64,
        sleep_fn: wp.uint64,
        busy: wp.array(dtype=wp.int64),
    ):
        last = member * STRIDE + 1  # where the member keeps the number of its last chunk
        if member == 0:
            last = DONE
        running = bool(True)
        while running:
            chunk = control[0]
            fresh = bool(True)
            if member > 0:
                if control[last] == chunk:
                    fresh = False  # a spare launch of its thread (after a Ctrl-C in the host): ran already
                    set_state(control, member, LEFT)
                else:
                    set_state(control, member, RUNNING)
            if fresh:
                count = int(control[1])
                parity = int(control[2])
                chunk_length = int(control[3])
                epoch = arrive[member * STRIDE]
                start = edges[member]
                end = edges[member + 1]
                if wp.static(not batched):
                    mark_boundary(start, end, lists, c, boundary, False)
                    team_barrier(arrive, member, members, epoch + wp.int64(1), yield_fn, sleep_fn)
                    mark_boundary(start, end, lists, c, boundary, True)
                    epoch = epoch + wp.int64(2)
                    team_barrier(arrive, member, members, epoch, yield_fn, sleep_fn)
                spent = wp.int64(0)
                for k in range(count):
                    # substep k reads what every member wrote in substep k - 1
                    src = pick((parity + k) % 2 == 1, buffer0, buffer1)
                    dst = pick((parity + k) % 2 == 0, buffer0, buffer1)
                    began = ticks()
                    if wp.static(batched):
                        for block in range(start, end):
                            block_substep(block, src, dst, lists, c, fluid, rec, scenes, k, count - 1 - k, chunk_length)
                        spent += ticks() - began
                        busy[member] = spent  # before the barrier: the caller reads it once the last one is passed
                        team_barrier(arrive, member, members, epoch + wp.int64(k + 1), yield_fn, sleep_fn)
                    else:
                        paused = began
                        resumed = began
                        sides = int(2)  # a dynamic loop: unrolled, it would make two call sites
                        for side in range(sides):  # the interior (0), then the boundary (1)
                            if side == 1:
                                paused = ticks()
                                team_wait(arrive, member, members, epoch + wp.int64(k), yield_fn, sleep_fn)
                                resumed = ticks()
                            for i in range(start, end):
                                # one call site: inlined (a call per particle would copy the seven structs)
                                if boundary[i] == side:
                                    particle_substep(i, src, dst, lists, c, fluid, rec, k, count - 1 - k, chunk_length)
                        spent += (paused - began) + (ticks() - resumed)
                        busy[member] = spent
                        team_publish(arrive, member, epoch + wp.int64(k + 1))
                if wp.static(not batched):
                    team_wait(arrive, member, members, epoch + wp.int64(count), yield_fn, sleep_fn)
                control[last] = chunk
            running = False
            if member > 0 and fresh:
                state = park(control, member, yield_fn)
                if state == CLAIMED:
                    running = True
                elif state == RECALLED:
                    set_state(control, member, LEFT)

    return dem_team_chunk
