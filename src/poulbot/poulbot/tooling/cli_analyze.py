"""(being written)"""


def add_verbs(verbs) -> None:
    pass
