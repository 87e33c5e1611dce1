"""placeholder"""
class SmoothFlow:
    def __init__(self, *a): raise NotImplementedError
