"""evacgym.envs"""
