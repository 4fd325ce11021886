"""What a run did: the summary metrics and verdict, and the stability analysis of Section 5
(Eq. 18 reconstructed, Eqs. 19-35 applied)."""
