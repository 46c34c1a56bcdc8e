"""The paper's data and tables (Lauri & Ritala, ICRA 2015, Section VI).

``numbers`` (the figures the paper publishes, Tables I-IV) and ``cases``
(reports/case1.md and reports/case2.md: the paper's tables beside ours, from stored
records).
"""
