"""The numbers the paper reports in Section VI, quoted for comparison.

These are the paper's published figures (Lauri & Ritala, ICRA 2015), typed
from its Tables I-IV; our reports print them beside the figures our code
measures.  Keys are horizons T, and MC simulation budgets for POMCP.
"""

#: Table I: average number of nodes expanded by exhaustive search (Case 1).
TABLE_I_NODES = {3: 4.0e2, 4: 3.8e3, 5: 3.6e4, 6: 3.5e5}

#: Table II: percentage of POMCP recommendations agreeing with optimal (Case 1).
TABLE_II_POMCP_AGREEMENT = {
    10: {2: 40.7, 3: 36.8, 4: 31.3, 5: 28.1, 6: 29.2},
    100: {2: 57.4, 3: 50.1, 4: 45.3, 5: 43.2, 6: 40.1},
    1000: {2: 69.5, 3: 62.2, 4: 54.0, 5: 47.6, 6: 46.8},
    10000: {2: 75.0, 3: 74.9, 4: 69.1, 5: 63.5, 6: 59.1},
}

#: Table III: POMCP performance loss (mean, max) compared to optimal (Case 1).
TABLE_III_POMCP_LOSS = {
    10: {
        2: (0.0749, 0.3930),
        3: (0.0948, 0.5278),
        4: (0.1061, 0.5283),
        5: (0.1084, 0.5587),
        6: (0.1175, 0.6278),
    },
    100: {
        2: (0.0298, 0.2296),
        3: (0.0518, 0.3299),
        4: (0.0584, 0.2953),
        5: (0.0642, 0.3251),
        6: (0.0670, 0.3968),
    },
    1000: {
        2: (0.0122, 0.1025),
        3: (0.0294, 0.1751),
        4: (0.0402, 0.2035),
        5: (0.0487, 0.3639),
        6: (0.0518, 0.2839),
    },
    10000: {
        2: (0.0064, 0.0503),
        3: (0.0168, 0.0893),
        4: (0.0261, 0.1399),
        5: (0.0317, 0.1816),
        6: (0.0380, 0.2020),
    },
}

#: Table IV: percentage of RTBSS solutions agreeing with optimal (Case 2).
TABLE_IV_RTBSS_AGREEMENT = {
    ("slow", "pu"): {2: 100.0, 3: 100.0, 4: 100.0, 5: 100.0, 6: 100.0},
    ("slow", "pk"): {2: 100.0, 3: 99.9, 4: 99.9, 5: 99.6, 6: 99.6},
    ("medium", "pu"): {2: 100.0, 3: 100.0, 4: 99.9, 5: 100.0, 6: 100.0},
    ("medium", "pk"): {2: 100.0, 3: 99.8, 4: 99.7, 5: 99.1, 6: 98.8},
    ("fast", "pu"): {2: 100.0, 3: 100.0, 4: 100.0, 5: 100.0, 6: 100.0},
    ("fast", "pk"): {2: 100.0, 3: 99.9, 4: 99.7, 5: 99.0, 6: 98.9},
}

#: Section VI-A: "Applying RTBSS with these bounds hence always finds the optimal
#: solution, which was verified in our simulations" (Case 1).
CASE1_RTBSS_AGREEMENT = 100.0
