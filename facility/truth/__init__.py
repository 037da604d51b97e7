"""The orbit truth of a facility run, run beside it in the same command (docs/truth.md).

``derive`` maps a facility scenario to its truth (the reference plant with the facility's
LWR, flight software, reference, client and sensors; the emulation dropped, field by
field), ``run`` runs it into ``RUN/truth/`` after the facility run, ``block`` computes the
summary's ``truth`` block, ``report`` the final table's lines.
"""
