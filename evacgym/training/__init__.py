"""evacgym.training"""
