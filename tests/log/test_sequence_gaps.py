from allegro_tools.log.sequence_gaps import MAX_GAP, GapTracker, gaps_of


def test_tracker_counts_gaps_losses_and_restarts():
    g = GapTracker()
    seqs = [0, 1, 2, 5, 6, 10, 0, 1]
    missing = [g.observe("A", s) for s in seqs]
    assert missing == [0, 0, 0, 2, 0, 3, 0, 0]
    assert (g.gaps, g.lost) == (2, 5)
    assert g.summary()["A"] == {"gaps": 2, "lost": 5, "restarts": 1}
    assert gaps_of(seqs) == (2, 5, 1)
    g.observe("B", 100)
    assert g.channels["B"].gaps == 0


def test_vectorised_matches_tracker_on_edge_cases():
    assert gaps_of([]) == (0, 0, 0) and gaps_of([7]) == (0, 0, 0)
    assert gaps_of([3, 3]) == (0, 0, 1)


def test_a_forged_sequence_is_a_restart_not_loss():
    """Anyone can publish a `sequence` of 2^63 - 1: that is another stream, not 9e18 lost messages
    (which would overflow the recorder's int64 status fields)."""

    seqs = [1, 2, 2**63 - 1, -2**63, 3, 4, 4 + MAX_GAP]
    t = GapTracker()
    for q in seqs:
        t.observe("S", q)
    assert (t.gaps, t.lost) == (1, MAX_GAP - 1)
    assert t.channels["S"].restarts == 3
    assert gaps_of(seqs) == (1, MAX_GAP - 1, 3)
