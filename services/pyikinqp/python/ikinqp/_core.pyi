"""Type stubs of the Rust extension (src/lib.rs); use the typed API in `ikinqp`."""

DOF: int

class Corrector:
    def __init__(self, model: str | None = None) -> None: ...
    def correct_json(self, request: str) -> str: ...
    def correct(
        self,
        q0: list[float],
        qd0: list[float],
        q1: list[float],
        obstacles: list[tuple[str, list[float], list[float], list[float]]],
        q_last_safe: list[float] | None,
        params_json: str | None,
    ) -> tuple[str, str, int, bytes, float, str, list[int], float]: ...
    def clearance(
        self, q: list[float], obstacles: list[tuple[str, list[float], list[float], list[float]]]
    ) -> tuple[float, str]: ...
    def fk_json(self, q: list[float]) -> str: ...
    def params_json(self) -> str: ...
