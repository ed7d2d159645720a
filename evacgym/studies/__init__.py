"""evacgym.evaluation"""
